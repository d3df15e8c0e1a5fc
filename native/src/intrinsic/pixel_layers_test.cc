#include "intrinsic/pixel_layers.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "testing/flat_lighting.h"

namespace sunshift {
namespace {

TEST(BoundaryBand, MarksBothSidesAndDilates) {
  Image v(10, 3, 1, 1.0f);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 5; ++x) v.at(x, y) = 0.0f;  // shadow on x < 5
  const Mask all(10, 3, 1, 1);
  const Mask band0 = BoundaryBand(v, all, 0);
  for (int x = 0; x < 10; ++x) EXPECT_EQ(band0.at(x, 1), (x == 4 || x == 5) ? 1 : 0) << x;
  const Mask band2 = BoundaryBand(v, all, 2);
  for (int x = 0; x < 10; ++x) EXPECT_EQ(band2.at(x, 0), (x >= 2 && x <= 7) ? 1 : 0) << x;
  // A boundary against a pixel outside the mask is no boundary.
  Mask part = all;
  for (int y = 0; y < 3; ++y) part.at(4, y) = 0;
  const Mask none = BoundaryBand(v, part, 1);
  for (uint8_t b : none.values()) EXPECT_EQ(b, 0);
}

// A flat-albedo plane, sun-lit except a shadowed rectangle with a 4-px linear penumbra; the proxy
// (and the labels) put the binary shadow edge in the middle of the penumbra.
struct PenumbraCase {
  static constexpr int kW = 64, kH = 48;
  View view{"v", "", Camera(CameraModel::kPinhole, kW, kH, {50, 50, kW / 2.0, kH / 2.0}), {}};
  PixelLighting lighting = testing::FlatLighting(kW, kH, 0.8f);
  VertexIrradiance irradiance;
  Image true_v{kW, kH, 1, 1.0f};
  Eigen::Vector3d sun{2.0, 1.8, 1.5};
  Eigen::Vector3f albedo{0.5f, 0.4f, 0.3f}, env{0.3f, 0.35f, 0.45f};

  PenumbraCase() {
    testing::BlankPhoto(&view, kW, kH);
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        // Penumbra x in [30, 34): v from 0 to 1; the binary edge at x = 32.
        const float v = std::clamp((x - 30 + 0.5f) / 4.0f, 0.0f, 1.0f);
        true_v.at(x, y) = v;
        lighting.visibility.at(x, y) = x < 32 ? 0.0f : 1.0f;
        for (int c = 0; c < 3; ++c) {
          lighting.sky_shading.at(x, y, c) = env[c];
          view.image.rgb.at(x, y, c) = albedo[c] * (v * static_cast<float>(sun[c]) * 0.8f + env[c]);
        }
      }
  }
};

TEST(PixelLayers, MattesThePenumbraAndRecoversTheAlbedo) {
  PenumbraCase scene;
  PixelLayersOptions options;
  options.matte_band_px = 2;
  const PixelLayersResult out = ComputePixelLayers(scene.view, scene.lighting, Image(), {}, scene.irradiance,
                                                   scene.sun, options);
  EXPECT_EQ(out.band_pixels, static_cast<size_t>(6 * PenumbraCase::kH));
  EXPECT_TRUE(out.matte.converged) << out.matte.message;
  const IntrinsicLayers binary = ProxyOnlyLayers(scene.view, scene.lighting, scene.sun);
  double worst_r = 0, worst_v = 0, binary_r = 0;
  for (int y = 0; y < PenumbraCase::kH; ++y)
    for (int x = 0; x < PenumbraCase::kW; ++x) {
      worst_v = std::max(worst_v, std::abs(double(out.layers.visibility.at(x, y)) - scene.true_v.at(x, y)));
      for (int c = 0; c < 3; ++c) {
        worst_r = std::max(worst_r, std::abs(double(out.layers.reflectance.at(x, y, c)) - scene.albedo[c]));
        binary_r = std::max(binary_r, std::abs(double(binary.reflectance.at(x, y, c)) - scene.albedo[c]));
      }
    }
  // The binary visibility is off by up to 0.375 in the penumbra (R by 0.21 of 0.5); the matte
  // follows the image's ramp (measured: v within 0.08, R within 0.093).
  EXPECT_LT(worst_v, 0.1);
  EXPECT_GT(binary_r, 0.15);
  EXPECT_LT(worst_r, 0.5 * binary_r);
  for (float v : out.layers.visibility.values()) EXPECT_TRUE(v >= 0.0f && v <= 1.0f);
}

// Hard cases (issue 5): finite outputs, the stated fallback, an assertion on the result.
bool AllFinite(const IntrinsicLayers& l) {
  for (const Image* im : {&l.reflectance, &l.sun_shading, &l.sky_shading, &l.indirect_shading, &l.visibility,
                          &l.shadow_label})
    for (float v : im->values())
      if (!std::isfinite(v)) return false;
  return true;
}

// The courtyard's GT penumbra is about 1 px wide: v is the lit fraction of the pixel, so the
// boundary's position inside the pixel is in the photo's intensity (I = R (v S_sun + S_env) is
// affine in v) and a 0.5 threshold of the matte can place it to sub-pixel accuracy. Every row has
// its edge at another sub-pixel position x_e; the binary labels cut at the nearest pixel border
// (off by up to 0.5 px), as the stage-5 labels do at best. With pixel centres at x + ½, the lit
// fraction of pixel x is clamp(x + 1 − x_e, 0, 1), and its linear interpolation between centres
// crosses 0.5 exactly at x_e.
double WorstEdgeError(int coarse_factor, float noise, int label_shift_px, double* worst_finite) {
  PenumbraCase scene;
  constexpr int kW = PenumbraCase::kW, kH = PenumbraCase::kH;
  std::vector<double> true_edge(kH);
  uint32_t state = 12345u;  // fixed-seed LCG: the same image on every run
  auto uniform = [&state] { state = state * 1664525u + 1013904223u; return (state >> 8) / 16777216.0f; };
  for (int y = 0; y < kH; ++y) {
    true_edge[y] = 30.0 + (y % 16) / 16.0 + 0.03125;  // 16 positions across a pixel
    const int cut = static_cast<int>(std::lround(true_edge[y])) + label_shift_px;
    for (int x = 0; x < kW; ++x) {
      const float v = std::clamp(static_cast<float>(x + 1 - true_edge[y]), 0.0f, 1.0f);
      scene.lighting.visibility.at(x, y) = x < cut ? 0.0f : 1.0f;
      for (int c = 0; c < 3; ++c)
        scene.view.image.rgb.at(x, y, c) = scene.albedo[c] * (v * static_cast<float>(scene.sun[c]) * 0.8f + scene.env[c]) *
                                           (1.0f + noise * (2.0f * uniform() - 1.0f));
    }
  }
  PixelLayersOptions options;
  options.matting.coarse_factor = coarse_factor;
  const PixelLayersResult out = ComputePixelLayers(scene.view, scene.lighting, Image(), {}, scene.irradiance, scene.sun,
                                                   options);
  EXPECT_TRUE(out.matte.converged) << out.matte.message;
  *worst_finite = AllFinite(out.layers) ? 0.0 : 1.0;
  double worst = 0;
  for (int y = 0; y < kH; ++y) {
    const Image& v = out.layers.visibility;
    int x = 1;
    while (x < kW && !(v.at(x - 1, y) < 0.5f && v.at(x, y) >= 0.5f)) ++x;
    if (x == kW) return INFINITY;  // no crossing in the row
    const double a = v.at(x - 1, y), b = v.at(x, y);
    const double crossing = (x - 0.5) + (0.5 - a) / std::max(1e-9, b - a);  // between the centres x − ½ and x + ½
    worst = std::max(worst, std::abs(crossing - true_edge[y]));
  }
  return worst;
}

TEST(PixelLayers, PlacesASubPixelShadowEdgeWithinAQuarterPixel) {
  double not_finite = 0;
  // Measured: worst 0.09–0.10 px at full resolution, 0.18–0.19 px at the default x2 coarse solve,
  // clean and with ±2 % multiplicative noise.
  for (int factor : {1, 2})
    for (float noise : {0.0f, 0.02f}) {
      EXPECT_LE(WorstEdgeError(factor, noise, 0, &not_finite), 0.25) << "coarse factor " << factor << ", noise " << noise;
      EXPECT_EQ(not_finite, 0.0);
    }
  // The limit (why the courtyard's F1 stalls at its boundaries): the 2-px band keeps the labels'
  // pixels beside the cut as the matte's hard constraints, so labels a whole pixel off leave the
  // edge 0.63 px off (measured): the matte cannot move a boundary past its tri-map.
  EXPECT_GT(WorstEdgeError(2, 0.0f, 1, &not_finite), 0.5);
  EXPECT_EQ(not_finite, 0.0);
}

TEST(PixelLayers, LabelsOverrideTheProxyEvenWhereItsNormalFacesAway) {
  PenumbraCase scene;
  // The labels put the whole image in light; a column faces away from the sun by the proxy.
  Image labels(PenumbraCase::kW, PenumbraCase::kH, 1, 1.0f);
  for (int y = 0; y < PenumbraCase::kH; ++y) {
    scene.lighting.sun_cosine.at(5, y) = 0.0f;
    labels.at(0, y) = 0.5f;  // unlabelled: reported as such
  }
  PixelLayersOptions trust_only;  // the cosine estimate off (its own test is below)
  trust_only.estimate_facing_away_sun = false;
  PixelLayersOptions geometry_first = trust_only;
  geometry_first.trust_labels_when_facing_away = false;
  const PixelLayersResult trusted =
      ComputePixelLayers(scene.view, scene.lighting, labels, {}, scene.irradiance, scene.sun, trust_only);
  const PixelLayersResult forced =
      ComputePixelLayers(scene.view, scene.lighting, labels, {}, scene.irradiance, scene.sun, geometry_first);
  for (int y = 0; y < PenumbraCase::kH; ++y) {
    // Default: the label's light wins over the approximate normal; S_sun stays 0 there, so R is
    // the same either way (I / S_env).
    EXPECT_EQ(trusted.layers.visibility.at(5, y), 1.0f);
    EXPECT_EQ(forced.layers.visibility.at(5, y), 0.0f);
    EXPECT_EQ(trusted.layers.sun_shading.at(5, y, 0), 0.0f);
    for (int c = 0; c < 3; ++c)
      EXPECT_FLOAT_EQ(trusted.layers.reflectance.at(5, y, c), forced.layers.reflectance.at(5, y, c));
    EXPECT_EQ(trusted.layers.shadow_label.at(20, y), 1.0f);
    EXPECT_GT(trusted.layers.visibility.at(20, y), 0.9f);
    EXPECT_EQ(trusted.layers.shadow_label.at(0, y), 0.5f);
  }
}

TEST(PixelLayers, FacingAwayLitPixelsCanTakeTheirNeighboursSunCosine) {
  // A column the proxy says faces away (cosine 0) is truly lit at the plane's cosine 0.8; its lit,
  // sun-facing neighbours of the same material give it that cosine back, and R the albedo.
  PenumbraCase scene;
  scene.lighting.visibility.Resize(PenumbraCase::kW, PenumbraCase::kH, 1, 1.0f);
  Image labels(PenumbraCase::kW, PenumbraCase::kH, 1, 1.0f);
  for (int y = 0; y < PenumbraCase::kH; ++y)
    for (int x = 0; x < PenumbraCase::kW; ++x)
      for (int c = 0; c < 3; ++c)
        scene.view.image.rgb.at(x, y, c) = scene.albedo[c] * (0.8f * static_cast<float>(scene.sun[c]) + scene.env[c]);
  for (int y = 0; y < PenumbraCase::kH; ++y) scene.lighting.sun_cosine.at(30, y) = 0.0f;
  PixelLayersOptions no_estimate;  // the default estimates
  no_estimate.estimate_facing_away_sun = false;
  const PixelLayersResult off =
      ComputePixelLayers(scene.view, scene.lighting, labels, {}, scene.irradiance, scene.sun, no_estimate);
  const PixelLayersResult on = ComputePixelLayers(scene.view, scene.lighting, labels, {}, scene.irradiance, scene.sun);
  EXPECT_EQ(off.facing_away_lit, static_cast<size_t>(PenumbraCase::kH));
  EXPECT_EQ(off.facing_away_sun, 0u);
  EXPECT_EQ(on.facing_away_sun, static_cast<size_t>(PenumbraCase::kH));
  for (int y = 0; y < PenumbraCase::kH; ++y)
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(on.layers.sun_shading.at(30, y, c), 0.8f * scene.sun[c], 1e-4) << y;
      EXPECT_NEAR(on.layers.reflectance.at(30, y, c), scene.albedo[c], 1e-4) << y;
      // Without the estimate R = I / S_env there: far too bright (clamped at 1).
      EXPECT_GT(off.layers.reflectance.at(30, y, c), 1.5f * scene.albedo[c]) << y;
    }
}

TEST(PixelLayers, NoBoundaryKeepsBinaryVisibilityAndBadBandThrows) {
  PenumbraCase scene;
  scene.lighting.visibility.Resize(PenumbraCase::kW, PenumbraCase::kH, 1, 1.0f);
  const PixelLayersResult out = ComputePixelLayers(scene.view, scene.lighting, Image(), {}, scene.irradiance, scene.sun);
  EXPECT_EQ(out.band_pixels, 0u);
  for (float v : out.layers.visibility.values()) EXPECT_EQ(v, 1.0f);
  for (float r : out.layers.reflectance.values()) EXPECT_TRUE(std::isfinite(r));
  PixelLayersOptions bad;
  bad.matte_band_px = -1;
  EXPECT_THROW(ComputePixelLayers(scene.view, scene.lighting, Image(), {}, scene.irradiance, scene.sun, bad), Error);
}

// Session 8, the other views' evidence in the tri-map (VoteTrimapOptions). The labels put the
// shadow edge 4 px into the lit side (x < 36 shadow; the true v crosses ½ between x = 31 and 32).
Image ShiftedLabels() {
  Image labels(PenumbraCase::kW, PenumbraCase::kH, 1, 1.0f);
  for (int y = 0; y < PenumbraCase::kH; ++y)
    for (int x = 0; x < 36; ++x) labels.at(x, y) = 0.0f;
  return labels;
}

int WrongSideColumns(const PixelLayersResult& out, const PenumbraCase& scene, int y) {
  int wrong = 0;
  for (int x = 0; x < PenumbraCase::kW; ++x)
    wrong += (out.layers.visibility.at(x, y) < 0.5f) != (scene.true_v.at(x, y) < 0.5f);
  return wrong;
}

TEST(PixelLayersVoteTrimap, WithoutAVoterTheTrimapIsTodaysExactly) {
  PenumbraCase scene;
  const Image labels = ShiftedLabels();
  const PixelLayersResult plain = ComputePixelLayers(scene.view, scene.lighting, labels, {}, scene.irradiance, scene.sun);
  PixelLayersOptions options;
  options.vote_trimap.enabled = true;
  const Image no_voter(PenumbraCase::kW, PenumbraCase::kH, 1, -1.0f);
  for (const Image* evidence : {&no_voter, static_cast<const Image*>(nullptr)}) {
    const PixelLayersResult voted = ComputePixelLayers(scene.view, scene.lighting, labels, {}, scene.irradiance,
                                                       scene.sun, options, evidence);
    EXPECT_EQ(voted.vote_demoted, 0u);
    EXPECT_EQ(voted.vote_soft, 0u);
    EXPECT_EQ(voted.band_pixels, plain.band_pixels);
    EXPECT_EQ(voted.layers.visibility.values(), plain.layers.visibility.values());
    EXPECT_EQ(voted.layers.reflectance.values(), plain.layers.reflectance.values());
  }
}

TEST(PixelLayersVoteTrimap, ConfidentVotersMoveTheMatteTowardTheirV) {
  PenumbraCase scene;
  const Image labels = ShiftedLabels();
  // The other views see the true v on x in [26, 42), no voter elsewhere.
  Image evidence(PenumbraCase::kW, PenumbraCase::kH, 1, -1.0f);
  for (int y = 0; y < PenumbraCase::kH; ++y)
    for (int x = 26; x < 42; ++x) evidence.at(x, y) = 1.0f - scene.true_v.at(x, y);
  PixelLayersOptions options;
  options.vote_trimap.enabled = false;  // on by default since session 9
  const PixelLayersResult plain = ComputePixelLayers(scene.view, scene.lighting, labels, {}, scene.irradiance,
                                                     scene.sun, options, &evidence);  // not enabled: ignored
  options.vote_trimap.enabled = true;
  const PixelLayersResult voted = ComputePixelLayers(scene.view, scene.lighting, labels, {}, scene.irradiance,
                                                     scene.sun, options, &evidence);
  EXPECT_TRUE(voted.matte.converged) << voted.matte.message;
  // Known shadow pixels x = 32..34 whose voters say lit (v̂ 0.625, 0.875, 1) become unknown.
  EXPECT_EQ(voted.vote_demoted, static_cast<size_t>(3 * PenumbraCase::kH));
  EXPECT_EQ(voted.vote_soft, static_cast<size_t>(5 * PenumbraCase::kH));  // those and the band 35, 36
  for (int y = 2; y < PenumbraCase::kH - 2; ++y) {
    EXPECT_EQ(WrongSideColumns(plain, scene, y), 4) << y;  // x = 32..35 shadow, truly lit
    // x = 32 (true v 0.625) stays below ½ next to the hard shadow constraint at x = 31 (measured
    // 0.449 from 0): the soft term is 1 % of λ; x = 33..35 cross to light.
    EXPECT_LE(WrongSideColumns(voted, scene, y), 1) << y;
    for (int x = 33; x < 36; ++x) EXPECT_GT(voted.layers.visibility.at(x, y), 0.5f) << x << " " << y;
    for (int x = 32; x < 36; ++x) EXPECT_GT(voted.layers.visibility.at(x, y), plain.layers.visibility.at(x, y));
  }
  for (const float v : voted.layers.visibility.values()) EXPECT_TRUE(v >= 0.0f && v <= 1.0f);
  // Voters split at ½ make a known pixel unknown without pulling it; no soft term: band only.
  Image split(PenumbraCase::kW, PenumbraCase::kH, 1, -1.0f);
  for (int y = 0; y < PenumbraCase::kH; ++y) split.at(20, y) = 0.5f;
  const PixelLayersResult undecided = ComputePixelLayers(scene.view, scene.lighting, labels, {}, scene.irradiance,
                                                         scene.sun, options, &split);
  EXPECT_EQ(undecided.vote_demoted, static_cast<size_t>(PenumbraCase::kH));
  EXPECT_EQ(undecided.vote_soft, 0u);
  options.vote_trimap.margin = 0.6;
  EXPECT_THROW(ComputePixelLayers(scene.view, scene.lighting, labels, {}, scene.irradiance, scene.sun, options, &split),
               Error);
}

TEST(PixelLayersHardCases, AllShadowAndShadowFreeViewsKeepTheirBinaryVisibility) {
  for (float label : {0.0f, 1.0f}) {
    PenumbraCase scene;
    const Image labels(PenumbraCase::kW, PenumbraCase::kH, 1, label);
    const PixelLayersResult out = ComputePixelLayers(scene.view, scene.lighting, labels, {}, scene.irradiance, scene.sun);
    EXPECT_TRUE(AllFinite(out.layers));
    EXPECT_EQ(out.band_pixels, 0u);  // fallback: no boundary, no matte
    for (float v : out.layers.visibility.values()) EXPECT_EQ(v, label);
  }
}

TEST(PixelLayersHardCases, GrazingSunCavitiesAndSaturatedPixelsStayFinite) {
  PenumbraCase scene;
  for (int y = 0; y < PenumbraCase::kH; ++y)
    for (int x = 0; x < PenumbraCase::kW; ++x) {
      if (y < 8) scene.lighting.sun_cosine.at(x, y) = 1e-6f;  // grazing sun: S_sun ≈ 0
      if (y >= 8 && y < 16)                                   // cavity: S_env = 0, in shadow
        for (int c = 0; c < 3; ++c) scene.lighting.sky_shading.at(x, y, c) = 0.0f;
      if (y >= 40) {  // saturated / non-finite pixels (masked by the reader)
        scene.view.image.valid.at(x, y) = 0;
        for (int c = 0; c < 3; ++c) scene.view.image.rgb.at(x, y, c) = y == 40 ? INFINITY : 1e30f;
      }
    }
  const PixelLayersResult out = ComputePixelLayers(scene.view, scene.lighting, Image(), {}, scene.irradiance, scene.sun);
  EXPECT_TRUE(AllFinite(out.layers));
  // Cavity in shadow: no light at all, so R = 0 (the guarded division), never Inf.
  for (int c = 0; c < 3; ++c) EXPECT_EQ(out.layers.reflectance.at(5, 12, c), 0.0f);
  // Everything stays in range, the saturated rows included (R clamped to [0, 1]).
  for (float r : out.layers.reflectance.values()) EXPECT_TRUE(r >= 0.0f && r <= kMaxReflectance);
  for (float v : out.layers.visibility.values()) EXPECT_TRUE(v >= 0.0f && v <= 1.0f);
}

}  // namespace
}  // namespace sunshift
