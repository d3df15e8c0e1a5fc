#include "intrinsic/band_env.h"

#include <gtest/gtest.h>

#include <cmath>

#include "intrinsic/refinement.h"
#include "testing/env.h"

namespace sunshift {
namespace {

using testing::ConstantEnv;

// A long wall (x = 0, |y| <= 100, 0 <= z <= kWallHeight) beside the pixels' ground strip, which is
// not part of the mesh (rays from the ground leave upwards). The wall's vertices are seen with zero
// radiance, so it only hides sky: S_ind = 0 and, for a constant sky L above the horizon, a ground
// point at distance d sees S_sky = L (1 − F) with the view factor of an infinite strip,
// F = (1 − d / sqrt(d² + H²)) / 2.
constexpr float kWallHeight = 1.0f;
constexpr int kWidth = 40, kHeight = 6;
constexpr float kStep = 0.05f;  // metres per pixel along x, starting at d = kStep

float Distance(int x) { return kStep * (x + 1); }

Mesh Wall() {
  Mesh mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices << 0, -100, 0, 0, 100, 0, 0, 100, kWallHeight, 0, -100, kWallHeight;
  mesh.triangles.resize(2, 3);
  mesh.triangles << 0, 1, 2, 0, 2, 3;
  return mesh;
}

// The ground strip as one view's pixel lighting: column x at distance Distance(x) from the wall.
PixelLighting Strip() {
  PixelLighting l;
  l.covered.Resize(kWidth, kHeight, 1, 1);
  l.normal_world.Resize(kWidth, kHeight, 3);
  l.position_world.Resize(kWidth, kHeight, 3);
  l.sun_cosine.Resize(kWidth, kHeight, 1, 0.7f);
  l.visibility.Resize(kWidth, kHeight, 1, 1.0f);
  l.sky_shading.Resize(kWidth, kHeight, 3);
  l.indirect_shading.Resize(kWidth, kHeight, 3);
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) {
      l.normal_world.at(x, y, 2) = 1.0f;
      l.position_world.at(x, y, 0) = Distance(x);
      l.position_world.at(x, y, 1) = 0.1f * (y - kHeight / 2);
    }
  return l;
}

float TrueSky(float sky, int x) {
  const double d = Distance(x), f = 0.5 * (1.0 - d / std::hypot(d, double(kWallHeight)));
  return static_cast<float>(sky * (1.0 - f));
}

const Eigen::Vector3f kSky(0.25f, 0.30f, 0.42f);
const Eigen::Vector3f kSun(3.0f, 2.7f, 2.2f);
const Eigen::Vector3f kAlbedo(0.5f, 0.4f, 0.3f);

// Stage-6 layers of the strip: a 4-px penumbra ramp centred at column `edge` (shadow on the wall's
// side), S_sun = kSun · 0.7, S_env the vertex splat's open-sky kSky everywhere (no dip), R = I / S.
// The photo is rendered with the true sky (the dip) and the true visibility.
struct StripView {
  Image photo;
  Image true_visibility;
  IntrinsicLayers layers;
};

StripView MakeStripView(int edge) {
  StripView s;
  s.photo.Resize(kWidth, kHeight, 3);
  s.true_visibility.Resize(kWidth, kHeight, 1);
  IntrinsicLayers& l = s.layers;
  l.sun_shading.Resize(kWidth, kHeight, 3);
  l.sky_shading.Resize(kWidth, kHeight, 3);
  l.indirect_shading.Resize(kWidth, kHeight, 3, 0.0f);
  l.visibility.Resize(kWidth, kHeight, 1);
  l.shadow_label.Resize(kWidth, kHeight, 1, 0.5f);
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) {
      const float v = std::clamp((x - edge + 2.0f) / 4.0f, 0.0f, 1.0f);
      s.true_visibility.at(x, y) = v;
      l.visibility.at(x, y) = v;
      for (int c = 0; c < 3; ++c) {
        l.sun_shading.at(x, y, c) = 0.7f * kSun[c];
        l.sky_shading.at(x, y, c) = kSky[c];
        s.photo.at(x, y, c) = kAlbedo[c] * (v * 0.7f * kSun[c] + TrueSky(kSky[c], x));
      }
    }
  DivideReflectance(s.photo, l, &l.reflectance);
  return s;
}

struct WallScene {
  Mesh mesh = Wall();
  RayTracer tracer{mesh};
  Points3f radiance = Points3f::Zero(4, 3);  // the wall is black: it only hides the sky
  std::vector<int> seen = std::vector<int>(4, 1);
};

TEST(BandEnv, TheBandsSkyShadingDipsWithTheWallsOcclusion) {
  const WallScene scene;
  StripView s = MakeStripView(12);
  BandEnvOptions options;
  IrradianceOptions rays;
  rays.rays_per_vertex = 4096;  // 64 x 64 strata: the estimator within 1 % of the analytic dip
  const BandEnvResult out = GatherBandEnvShading(scene.tracer, s.photo, Strip(), scene.radiance, scene.seen,
                                                 ConstantEnv(kSky, true), rays, 0, options, &s.layers);
  // The boundary pixels sit at columns 11-12 (either side of v = 0.5); the band reaches 10 steps.
  EXPECT_EQ(out.pixels, static_cast<size_t>(kHeight) * 22);  // columns 1..22
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) {
      const int steps = x <= 11 ? 11 - x : x - 12;
      for (int c = 0; c < 3; ++c) {
        const float sky = s.layers.sky_shading.at(x, y, c);
        ASSERT_TRUE(std::isfinite(sky));
        EXPECT_EQ(s.layers.indirect_shading.at(x, y, c), 0.0f);
        if (steps <= options.band_px - options.feather_px)  // fully gathered: the analytic dip
          EXPECT_NEAR(sky, TrueSky(kSky[c], x), 0.01f * kSky[c]) << x;
        else if (steps > options.band_px)  // off the band: the splat, untouched
          EXPECT_EQ(sky, kSky[c]);
        else  // feather: between the two
          EXPECT_TRUE(sky >= TrueSky(kSky[c], x) - 0.01f * kSky[c] && sky <= kSky[c] + 1e-6f) << x;
      }
    }
  // The dip is real (1 - F = 0.62 at column 4, 0.25 m from the wall; 0.76 at the boundary, 0.6 m)
  // and the report says so.
  EXPECT_LT(s.layers.sky_shading.at(4, 0, 2), 0.65f * kSky[2]);
  EXPECT_LT(out.mean_log_ratio[2], -0.1);
  // R = I / S again: the shadow side's reflectance is the albedo once S_env is right.
  EXPECT_NEAR(s.layers.reflectance.at(5, 2, 0), kAlbedo[0], 0.01f);
}

TEST(BandEnv, StageSevenOnTheGatheredShadingIsUnbiasedAndTheShadowSidesReflectanceIsRight) {
  // 1.4 m from the 1-m wall the splat's S_env (the open sky) is 9-10 % above the truth on both sides
  // of the boundary. Stage 7's pairs then recover the level at the boundary (the penumbra re-solve
  // is unbiased either way on this clean strip: the courtyard's -0.04 bias is not the dip, see
  // docs/solvers.md), but the shadow side's R = I / S_env off the pairs stays 9 % low without the
  // gathered S_env.
  const WallScene scene;
  struct Outcome { double penumbra_bias, stage6_shadow_r, stage7_far_shadow_r; };
  auto run = [&](bool gather) {
    StripView s = MakeStripView(28);
    if (gather)
      GatherBandEnvShading(scene.tracer, s.photo, Strip(), scene.radiance, scene.seen, ConstantEnv(kSky, true),
                           IrradianceOptions(), 0, BandEnvOptions(), &s.layers);
    Outcome o{0, s.layers.reflectance.at(22, 2, 1) / kAlbedo[1], 0};
    const Mask covered(kWidth, kHeight, 1, 1);
    RefinementOptions options;
    options.penumbra_sun_share_power = 0.0f;  // the re-solve alone, not blended with the (here exact) matte
    options.shadow_resolve_px = 0;
    const RefinementResult refined = RefineLayers(s.photo, covered, &s.layers, options);
    EXPECT_GT(refined.pairs, 0);
    EXPECT_GT(refined.penumbra_pixels, 0u);
    int n = 0;
    for (int y = 0; y < kHeight; ++y)
      for (int x = 0; x < kWidth; ++x) {
        const float truth = s.true_visibility.at(x, y);
        EXPECT_TRUE(std::isfinite(s.layers.visibility.at(x, y)));
        if (!(truth > 0.0f && truth < 1.0f)) continue;
        o.penumbra_bias += s.layers.visibility.at(x, y) - truth;
        ++n;
      }
    o.penumbra_bias /= n;
    o.stage7_far_shadow_r = s.layers.reflectance.at(20, 2, 1) / kAlbedo[1];  // 6 px beyond the pairs' reach
    return o;
  };
  const Outcome splat = run(false), gathered = run(true);
  EXPECT_LT(std::abs(gathered.penumbra_bias), 0.005);
  EXPECT_LT(std::abs(splat.penumbra_bias), 0.005);
  EXPECT_NEAR(gathered.stage6_shadow_r, 1.0, 0.01);
  EXPECT_NEAR(gathered.stage7_far_shadow_r, 1.0, 0.01);
  EXPECT_LT(splat.stage6_shadow_r, 0.93);  // the error the gather removes (the test can fail)
}

TEST(BandEnv, NoSkyAndACavityStayFinite) {
  const WallScene scene;
  // No sky at all: every escaping ray is observed non-sky (indirect); S_sky = 0, R finite.
  {
    StripView s = MakeStripView(12);
    GatherBandEnvShading(scene.tracer, s.photo, Strip(), scene.radiance, scene.seen,
                         ConstantEnv(kSky, false), IrradianceOptions(), 0, BandEnvOptions(), &s.layers);
    for (int x = 4; x <= 19; ++x)  // fully gathered (<= 7 steps from the boundary)
      for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(s.layers.sky_shading.at(x, 0, c), 0.0f);
        EXPECT_GT(s.layers.indirect_shading.at(x, 0, c), 0.0f);
        EXPECT_TRUE(std::isfinite(s.layers.reflectance.at(x, 0, c)));
      }
  }
  // A cavity: the strip's points inside a closed black box, S_env = 0 there; R = 0 in the shadow
  // (guarded division), finite everywhere, and the mean ratio skips the zeros.
  {
    Mesh box;
    box.vertices.resize(8, 3);
    for (int i = 0; i < 8; ++i)
      box.vertices.row(i) << (i & 1 ? 3.f : -1.f), (i & 2 ? 1.f : -1.f), (i & 4 ? 1.f : -0.5f);
    box.triangles.resize(12, 3);
    box.triangles << 0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4, 2, 6, 3, 3, 6, 7, 0, 4, 2, 2, 4, 6, 1, 3,
        5, 3, 7, 5;
    const RayTracer tracer(box);
    StripView s = MakeStripView(12);
    const BandEnvResult out = GatherBandEnvShading(tracer, s.photo, Strip(), Points3f::Zero(8, 3), std::vector<int>(8, 1),
                                                   ConstantEnv(kSky, true), IrradianceOptions(), 0, BandEnvOptions(),
                                                   &s.layers);
    EXPECT_GT(out.pixels, 0u);
    EXPECT_EQ(out.mean_log_ratio.norm(), 0.0);
    for (int x = 0; x < kWidth; ++x)
      for (int c = 0; c < 3; ++c) {
        const float r = s.layers.reflectance.at(x, 0, c);
        ASSERT_TRUE(std::isfinite(r));
        EXPECT_GE(r, 0.0f);
        EXPECT_LE(r, kMaxReflectance);
      }
    EXPECT_EQ(s.layers.sky_shading.at(5, 0, 0), 0.0f);  // fully gathered, 6 steps from the boundary
    EXPECT_EQ(s.layers.reflectance.at(5, 0, 0), 0.0f);  // v = 0 and S_env = 0: no light, R = 0
  }
}

TEST(BandEnv, BoundaryFreeViewIsUntouchedAndBadOptionsAreRefused) {
  const WallScene scene;
  StripView s = MakeStripView(-10);  // all lit: no boundary
  const Image before = s.layers.sky_shading;
  const BandEnvResult out = GatherBandEnvShading(scene.tracer, s.photo, Strip(), scene.radiance, scene.seen,
                                                 ConstantEnv(kSky, true), IrradianceOptions(), 0, BandEnvOptions(),
                                                 &s.layers);
  EXPECT_EQ(out.pixels, 0u);
  EXPECT_EQ(s.layers.sky_shading.values(), before.values());
  BandEnvOptions bad;
  bad.band_px = -1;
  EXPECT_THROW(GatherBandEnvShading(scene.tracer, s.photo, Strip(), scene.radiance, scene.seen,
                                    ConstantEnv(kSky, true), IrradianceOptions(), 0, bad, &s.layers),
               Error);
}

}  // namespace
}  // namespace sunshift
