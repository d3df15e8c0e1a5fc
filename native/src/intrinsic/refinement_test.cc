#include "intrinsic/refinement.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <iostream>

#include "core/error.h"

namespace sunshift {
namespace {

// The layers of a w × h synthetic boundary before its pixels are filled in: S_ind = 0 and every
// pixel unlabelled (0.5); sun, sky and visibility set per pixel by the caller.
void AllocateBoundaryLayers(int w, int h, IntrinsicLayers* layers) {
  layers->sun_shading.Resize(w, h, 3);
  layers->sky_shading.Resize(w, h, 3);
  layers->indirect_shading.Resize(w, h, 3, 0.0f);
  layers->visibility.Resize(w, h, 1);
  layers->shadow_label.Resize(w, h, 1, 0.5f);
}

// Flat albedo, a shadow on x < 40 with a 2-px penumbra; the layers' S_env is 40 % too low, so the
// stage-6 reflectance jumps at the boundary (too bright in the shadow). The pairs' offsets raise
// S_env and make the two sides agree next to the boundary (w = 0.01 lets the offset fade over
// ~10 px: the jump between x = 30 and 50 only halves).
TEST(Refinement, PairsEqualiseTheReflectanceAcrossTheBoundary) {
  const int w = 80, h = 40;
  const Eigen::Vector3f albedo(0.5f, 0.45f, 0.4f), sun(2.0f, 1.9f, 1.7f), env(0.3f, 0.35f, 0.45f);
  Image radiance(w, h, 3);
  Mask covered(w, h, 1, 1);
  IntrinsicLayers layers;
  AllocateBoundaryLayers(w, h, &layers);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float v = std::clamp((x - 39 + 0.5f) / 2.0f, 0.0f, 1.0f);
      layers.visibility.at(x, y) = v;
      for (int c = 0; c < 3; ++c) {
        radiance.at(x, y, c) = albedo[c] * (v * sun[c] + env[c]);
        layers.sun_shading.at(x, y, c) = sun[c];
        layers.sky_shading.at(x, y, c) = 0.6f * env[c];
      }
    }
  DivideReflectance(radiance, layers, &layers.reflectance);
  auto jump = [&](const IntrinsicLayers& l) {
    double worst = 0;
    for (int c = 0; c < 3; ++c)
      worst = std::max(worst, std::abs(std::log(double(l.reflectance.at(36, 20, c)) / l.reflectance.at(43, 20, c))));
    return worst;
  };
  const double before = jump(layers);
  RefinementOptions options;
  options.max_reflectance_distance = 2.0f;  // the stage-6 reflectances differ by ~50 % here
  const RefinementResult result = RefineLayers(radiance, covered, &layers, options);
  const double after = jump(layers);
  std::cout << "log R jump " << before << " -> " << after << "; " << result.message << "\n";
  EXPECT_GT(result.pairs, 10);
  EXPECT_TRUE(result.env.converged);
  EXPECT_GT(before, 0.3);
  EXPECT_LT(after, 0.25 * before);
  for (float r : layers.reflectance.values()) EXPECT_TRUE(std::isfinite(r) && r >= 0.0f && r <= 1.0f);
  for (float v : layers.visibility.values()) EXPECT_TRUE(v >= 0.0f && v <= 1.0f);
}

TEST(Refinement, NoBoundaryLeavesTheLayersUnchanged) {
  const int w = 20, h = 10;
  Image radiance(w, h, 3, 0.2f);
  IntrinsicLayers layers;
  layers.sun_shading.Resize(w, h, 3, 1.0f);
  layers.sky_shading.Resize(w, h, 3, 0.2f);
  layers.indirect_shading.Resize(w, h, 3, 0.0f);
  layers.visibility.Resize(w, h, 1, 1.0f);
  DivideReflectance(radiance, layers, &layers.reflectance);
  const Image before = layers.reflectance;
  const RefinementResult result = RefineLayers(radiance, Mask(w, h, 1, 1), &layers);
  EXPECT_EQ(result.pairs, 0);
  EXPECT_EQ(layers.reflectance.values(), before.values());
}

TEST(RefinementHardCases, PairsWithEqualIntensitiesAreRejected) {
  // A "boundary" in v that the image does not show (I_l ≈ I_s): eq. 3.19 would divide by ~0.
  const int w = 40, h = 20;
  Image radiance(w, h, 3, 0.3f);
  IntrinsicLayers layers;
  layers.sun_shading.Resize(w, h, 3, 1.0f);
  layers.sky_shading.Resize(w, h, 3, 0.2f);
  layers.indirect_shading.Resize(w, h, 3, 0.0f);
  layers.visibility.Resize(w, h, 1, 1.0f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < 20; ++x) layers.visibility.at(x, y) = 0.0f;
  DivideReflectance(radiance, layers, &layers.reflectance);
  RefinementOptions options;
  options.max_reflectance_distance = 10.0f;  // only the intensity gap can reject them
  options.max_ratio_error = 100.0f;
  const RefinementResult result = RefineLayers(radiance, Mask(w, h, 1, 1), &layers, options);
  EXPECT_EQ(result.pairs, 0);
  EXPECT_GT(result.rejected, 0);
  for (float r : layers.reflectance.values()) EXPECT_TRUE(std::isfinite(r));
}

TEST(RefinementHardCases, CavityWithZeroEnvShadingIsReconstrainedNotNegative) {
  // Same as the boundary case, but a cavity strip with S_env = 0 right at the shadow side: the
  // offsets pull S_env^n below 0 there unless re-constrained (thesis §3.5.2).
  const int w = 80, h = 40;
  Image radiance(w, h, 3);
  IntrinsicLayers layers;
  layers.sun_shading.Resize(w, h, 3, 2.0f);
  layers.sky_shading.Resize(w, h, 3, 0.3f);
  layers.indirect_shading.Resize(w, h, 3, 0.0f);
  layers.visibility.Resize(w, h, 1, 1.0f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool shadow = x < 40;
      layers.visibility.at(x, y) = shadow ? 0.0f : 1.0f;
      const float true_env = 0.2f;  // layers overestimate S_env: offsets are negative
      for (int c = 0; c < 3; ++c) radiance.at(x, y, c) = 0.5f * ((shadow ? 0.0f : 2.0f) + true_env);
      if (x >= 30 && x < 34)
        for (int c = 0; c < 3; ++c) layers.sky_shading.at(x, y, c) = 0.0f;
    }
  DivideReflectance(radiance, layers, &layers.reflectance);
  RefinementOptions options;
  options.max_reflectance_distance = 2.0f;
  const RefinementResult result = RefineLayers(radiance, Mask(w, h, 1, 1), &layers, options);
  EXPECT_GT(result.pairs, 0) << result.message;
  EXPECT_GT(result.env.reconstrained, 0u) << result.message;  // the re-constraint ran
  EXPECT_EQ(result.env.remaining_negative, 0u);
  for (int i = 0; i < 3 * w * h; ++i) {
    EXPECT_GE(layers.sky_shading.values()[i], 0.0f);
    EXPECT_TRUE(std::isfinite(layers.reflectance.values()[i]));
  }
}

// A shadow whose penumbra is, on every other block of 4 rows, wider than the labels' 2-px matte
// band: true v ramps 0 -> 0.4 over x = 50..58 where the layers say v = 0, so stage 6's
// R = I / S_env is up to 2.3x too bright there. The pairs of those rows fail the same-reflectance
// test; from the pairs of the rows beside them stage 7 gives the labelled-shadow pixels sunlight,
// capped below v = 0.5 so that they stay shadow. Flat albedo.
struct WidePenumbra {
  static constexpr int w = 120, h = 40;
  Eigen::Vector3f sun{2.0f, 1.9f, 1.7f}, env{0.3f, 0.35f, 0.45f};
  Image radiance{w, h, 3};
  IntrinsicLayers layers;
  WidePenumbra(bool penumbra, Eigen::Vector3f stripe_tint = Eigen::Vector3f::Ones()) {
    AllocateBoundaryLayers(w, h, &layers);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const float v = std::clamp((x - 59 + 0.5f) / 2.0f, 0.0f, 1.0f);  // labels + 2-px matte
        const float v_true = penumbra && Wide(y) ? std::max(v, std::clamp((x - 50) / 20.0f, 0.0f, 0.45f)) : v;
        Eigen::Vector3f albedo(0.5f, 0.45f, 0.4f);
        if (x >= 50 && x < 55) albedo = albedo.cwiseProduct(stripe_tint);
        layers.visibility.at(x, y) = v;
        for (int c = 0; c < 3; ++c) {
          radiance.at(x, y, c) = albedo[c] * (v_true * sun[c] + env[c]);
          layers.sun_shading.at(x, y, c) = sun[c];
          layers.sky_shading.at(x, y, c) = env[c];
        }
      }
    DivideReflectance(radiance, layers, &layers.reflectance);
  }
  static bool Wide(int y) { return (y / 4) % 2 == 1; }
  // Worst |log R / albedo| over the shadow-side pixels x0..x1 (of the wide-penumbra rows if `wide`).
  double Error(const IntrinsicLayers& l, int x0, int x1, bool wide, Eigen::Vector3f tint = Eigen::Vector3f::Ones()) const {
    double worst = 0;
    for (int y = 1; y + 1 < h; ++y)
      for (int x = x0; x <= x1 && (Wide(y) || !wide); ++x)
        for (int c = 0; c < 3; ++c) {
          const float albedo = 0.5f * std::array{1.0f, 0.9f, 0.8f}[c] * (x >= 50 && x < 55 ? tint[c] : 1.0f);
          worst = std::max(worst, std::abs(std::log(double(l.reflectance.at(x, y, c)) / albedo)));
        }
    return worst;
  }
};

TEST(Refinement, LabelledShadowInAWidePenumbraGetsSunlight) {
  WidePenumbra scene(true);
  const double before = scene.Error(scene.layers, 48, 57, true);
  RefinementOptions off;
  off.shadow_resolve_px = 0;
  IntrinsicLayers without = scene.layers;
  RefineLayers(scene.radiance, Mask(scene.w, scene.h, 1, 1), &without, off);
  const Image labels = scene.layers.visibility;
  const RefinementResult result = RefineLayers(scene.radiance, Mask(scene.w, scene.h, 1, 1), &scene.layers);
  const double after = scene.Error(scene.layers, 48, 57, true), after_off = scene.Error(without, 48, 57, true);
  std::cout << "max |log R error| in the penumbra " << before << " -> " << after << " (" << after_off
            << " without); " << result.message << "\n";
  EXPECT_GT(result.shadow_pixels_resolved, 0u);
  EXPECT_GT(before, 0.8);
  EXPECT_GT(after_off, 0.5 * before);  // the S_env offsets alone do not remove it
  EXPECT_LT(after, 0.01);  // R to 1 % (measured 1.5e-7: the pairs beside are exact)
  for (size_t i = 0; i < labels.values().size(); ++i) {
    if (labels.values()[i] <= 0.0f) {
      EXPECT_LT(scene.layers.visibility.values()[i], 0.5f);  // still shadow
    }
  }
  for (float r : scene.layers.reflectance.values()) EXPECT_TRUE(std::isfinite(r) && r >= 0.0f && r <= 1.0f);
}

TEST(RefinementHardCases, AnAlbedoChangeInsideTheShadowIsNotTakenForSunlight) {
  // No penumbra beyond the band, but a stripe of another colour at x = 50..54 in the shadow: its
  // light beyond S_env has S_env's colour, not the sun's, and its v stays 0 (R stays exact).
  const Eigen::Vector3f tint(1.0f, 1.3f, 1.8f);
  WidePenumbra scene(false, tint);
  ASSERT_LT(scene.Error(scene.layers, 48, 57, false, tint), 1e-5);
  const RefinementResult result = RefineLayers(scene.radiance, Mask(scene.w, scene.h, 1, 1), &scene.layers);
  for (int y = 0; y < scene.h; ++y)
    for (int x = 50; x < 55; ++x) EXPECT_EQ(scene.layers.visibility.at(x, y), 0.0f) << x << ", " << y;
  EXPECT_LT(scene.Error(scene.layers, 48, 57, false, tint), 1e-3) << result.message;
}

// A soft shadow edge along x: the sun disk's penumbra, a linear ramp of `width` px whose v = 0.5
// crossing sits at x = `crossing` (pixel centres at x + 0.5), shadow on the left. Flat albedo.
struct SoftEdge {
  static constexpr int w = 80, h = 24;
  static constexpr float crossing = 40.3f, width = 4.0f;
  Eigen::Vector3f albedo{0.5f, 0.45f, 0.4f}, sun{2.0f, 1.9f, 1.7f}, env{0.3f, 0.35f, 0.45f};
  static float TrueV(float x) { return std::clamp((x + 0.5f - crossing) / width + 0.5f, 0.0f, 1.0f); }
  // Radiance with S_env scaled by env_scale(x) (1: the layers' S_env is exact); the layers get a
  // flat S_env and `matte(x)` as their stage-6 visibility.
  template <class EnvScale, class Matte>
  void Build(EnvScale env_scale, Matte matte, Image* radiance, IntrinsicLayers* layers) const {
    radiance->Resize(w, h, 3);
    AllocateBoundaryLayers(w, h, layers);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        layers->visibility.at(x, y) = matte(x);
        for (int c = 0; c < 3; ++c) {
          radiance->at(x, y, c) = albedo[c] * (TrueV(x) * sun[c] + env_scale(x) * env[c]);
          layers->sun_shading.at(x, y, c) = sun[c];
          layers->sky_shading.at(x, y, c) = env[c];
        }
      }
    DivideReflectance(*radiance, *layers, &layers->reflectance);
  }
};

// Where row y of v first rises through `level` (linear between pixel centres), -1 if it does not.
float RisingCrossing(const Image& v, int y, float level) {
  for (int x = 0; x + 1 < v.width(); ++x) {
    const float a = v.at(x, y), b = v.at(x + 1, y);
    if (a < level && b >= level) return x + 0.5f + (level - a) / (b - a);
  }
  return -1.0f;
}

struct EdgeFit {
  double crossing = 0, width = 0;  // mean over the rows: the v = 0.5 crossing, the 0.1-0.9 rise
};

EdgeFit FitEdge(const Image& v) {
  EdgeFit fit;
  for (int y = 0; y < v.height(); ++y) {
    fit.crossing += RisingCrossing(v, y, 0.5f) / v.height();
    fit.width += (RisingCrossing(v, y, 0.9f) - RisingCrossing(v, y, 0.1f)) / v.height();
  }
  return fit;
}

TEST(RefinementPenumbra, SoftEdgeCrossingWithinAQuarterPixelAndNotWidened) {
  // Exact layers; the stage-6 matte has the right width but its crossing 0.5 px into the light.
  const SoftEdge edge;
  Image radiance;
  IntrinsicLayers layers;
  edge.Build([](int) { return 1.0f; }, [](int x) { return SoftEdge::TrueV(x - 0.5f); }, &radiance, &layers);
  const EdgeFit truth_fit = [&] {
    Image v(SoftEdge::w, SoftEdge::h, 1);
    for (int y = 0; y < SoftEdge::h; ++y)
      for (int x = 0; x < SoftEdge::w; ++x) v.at(x, y) = SoftEdge::TrueV(x);
    return FitEdge(v);
  }();
  const EdgeFit matte_fit = FitEdge(layers.visibility);
  RefinementOptions options;
  options.max_reflectance_distance = 2.0f;  // the shifted matte makes the stage-6 R differ by ~40 % across
  const RefinementResult result = RefineLayers(radiance, Mask(SoftEdge::w, SoftEdge::h, 1, 1), &layers, options);
  const EdgeFit fit = FitEdge(layers.visibility);
  std::cout << "crossing: truth " << truth_fit.crossing << ", matte " << matte_fit.crossing << ", refined "
            << fit.crossing << "; 10-90 width: truth " << truth_fit.width << ", refined " << fit.width << "; "
            << result.message << "\n";
  EXPECT_GT(result.penumbra_pixels, 0u);
  EXPECT_NEAR(truth_fit.crossing, SoftEdge::crossing, 1e-3);
  EXPECT_NEAR(matte_fit.crossing, SoftEdge::crossing + 0.5, 1e-3);
  EXPECT_NEAR(fit.crossing, SoftEdge::crossing, 0.25);
  EXPECT_LT(fit.width, truth_fit.width + 0.25);
  for (float v : layers.visibility.values()) EXPECT_TRUE(v >= 0.0f && v <= 1.0f);
}

TEST(RefinementPenumbra, EnvDipNextToTheCasterDoesNotWidenTheShadow) {
  // The courtyard's failure mode: S_env is 40 % lower next to the caster than the layers' (diffused
  // across the band) say; the photo's extra darkening there reads as lost sun to the re-solve.
  // The matte is exact. The re-solve alone (power 0) moves the crossing into the light; the
  // sun-share blend (a = 0.70 here) must move it at most 0.8 times as far and stay within 0.25 px.
  const SoftEdge edge;
  auto dip = [](int x) { return 1.0f - 0.4f * std::exp(-std::abs(x + 0.5f - SoftEdge::crossing) / 3.0f); };
  auto refined_crossing = [&](float power) {
    Image radiance;
    IntrinsicLayers layers;
    edge.Build(dip, [](int x) { return SoftEdge::TrueV(x); }, &radiance, &layers);
    RefinementOptions options;
    options.penumbra_sun_share_power = power;
    const RefinementResult result = RefineLayers(radiance, Mask(SoftEdge::w, SoftEdge::h, 1, 1), &layers, options);
    EXPECT_GT(result.penumbra_pixels, 0u) << result.message;
    for (float v : layers.visibility.values()) EXPECT_TRUE(v >= 0.0f && v <= 1.0f);
    return FitEdge(layers.visibility).crossing;
  };
  const double alone = refined_crossing(0.0f), blended = refined_crossing(2.0f);
  std::cout << "crossing " << SoftEdge::crossing << ": re-solve alone " << alone << ", blended " << blended << "\n";
  EXPECT_GT(alone - SoftEdge::crossing, 0.1);  // the widening this guards against
  EXPECT_LT(std::abs(blended - SoftEdge::crossing), 0.25);
  EXPECT_LT(std::abs(blended - SoftEdge::crossing), 0.8 * std::abs(alone - SoftEdge::crossing));
}

TEST(RefinementHardCases, PenumbraWithZeroEnvDarkPixelsAndTinySunStaysFinite) {
  // S_env ≈ 0 in the layers (sun share 1), penumbra pixels with zero radiance, S_sun ~ 1e-7 on
  // some rows: v in [0, 1] and R finite everywhere, and the re-solve ran.
  const SoftEdge edge;
  Image radiance;
  IntrinsicLayers layers;
  edge.Build([](int) { return 1.0f; }, [](int x) { return SoftEdge::TrueV(x); }, &radiance, &layers);
  for (int y = 0; y < SoftEdge::h; ++y)
    for (int x = 0; x < SoftEdge::w; ++x)
      for (int c = 0; c < 3; ++c) {
        layers.sky_shading.at(x, y, c) = 1e-6f;
        if (x == 40 && y % 3 == 0) radiance.at(x, y, c) = 0.0f;
        if (y % 5 == 0) layers.sun_shading.at(x, y, c) = 1e-7f;
      }
  RefinementOptions options;
  options.max_reflectance_distance = 100.0f;  // S_env ≈ 0 makes the pairs' stage-6 R and ratios meaningless
  options.max_ratio_error = 1e12f;
  const RefinementResult result = RefineLayers(radiance, Mask(SoftEdge::w, SoftEdge::h, 1, 1), &layers, options);
  std::cout << result.message << "\n";
  EXPECT_GT(result.penumbra_pixels, 0u);
  for (float v : layers.visibility.values()) EXPECT_TRUE(v >= 0.0f && v <= 1.0f);
  for (float r : layers.reflectance.values()) EXPECT_TRUE(std::isfinite(r));
  options.penumbra_sun_share_power = -1.0f;
  EXPECT_THROW(RefineLayers(radiance, Mask(SoftEdge::w, SoftEdge::h, 1, 1), &layers, options), Error);
}

}  // namespace
}  // namespace sunshift
