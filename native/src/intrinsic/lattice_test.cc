#include "intrinsic/lattice.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "intrinsic/refinement.h"

namespace sunshift {
namespace {

// Lit fraction of the pixel row [y, y + 1) under shadow stripes [phase + k·period, phase + k·period + width).
float StripeLitFraction(double y, double phase, double period, double width) {
  double shadow = 0;
  const double k0 = std::floor((y - phase - width) / period);
  for (double k = k0; k <= k0 + 3; ++k) {
    const double a = phase + k * period, b = a + width;
    shadow += std::max(0.0, std::min(y + 1, b) - std::max(y, a));
  }
  return static_cast<float>(1.0 - std::clamp(shadow, 0.0, 1.0));
}

// Stage-7 input of a brick-paved ground (12 x 6-px stones of two tones mixed at random, 1-px
// neutral dark mortar joints, ±3 % fine texture; fixed-seed LCG) under a warm sun and a blue sky.
// Inside the lattice rectangle a slat lattice's shadow: stripes 3.2 px wide at a 5-px period, lit
// gaps of 1.8 px (so the lit pixels are partly lit, GT v 0.55-1 as on the courtyard), the phase
// drifting 0.1 px per column so every sub-pixel position occurs; below it a beam's full shadow.
// The labels are what the courtyard's pixel cut gives there: the whole lattice and the beam shadow,
// lit elsewhere. `kind` replaces the stripes: kBrightStripes = a full shadow over the rectangle
// with neutral stripes of albedo x1.8 at the same period (an albedo pattern, not light).
struct LatticeScene {
  enum Kind { kShadowStripes, kBrightStripes };
  static constexpr int kW = 96, kH = 56;
  static constexpr int kX0 = 24, kX1 = 72, kY0 = 16, kY1 = 28, kBeamY1 = 34;
  Image radiance{kW, kH, 3, 0.0f};
  Image true_v{kW, kH, 1, 1.0f};
  Mask joint{kW, kH, 1, 0};
  IntrinsicLayers layers;
  Eigen::Vector3f sun{1.43f * 0.64f, 1.36f * 0.64f, 1.26f * 0.64f}, env{0.20f, 0.24f, 0.32f};

  explicit LatticeScene(Kind kind = kShadowStripes, float sun_scale = 1.0f, float env_scale = 1.0f) {
    layers.sun_shading.Resize(kW, kH, 3);
    layers.sky_shading.Resize(kW, kH, 3);
    layers.indirect_shading.Resize(kW, kH, 3, 0.0f);
    layers.visibility.Resize(kW, kH, 1, 1.0f);
    layers.shadow_label.Resize(kW, kH, 1, 1.0f);
    uint32_t state = 2024u;
    auto uniform = [&state] { state = state * 1664525u + 1013904223u; return (state >> 8) / 16777216.0f; };
    float mix[16][16];
    for (auto& row : mix)
      for (float& m : row) m = uniform();
    const Eigen::Vector3f tone_a(0.42f, 0.40f, 0.36f), tone_b(0.50f, 0.46f, 0.40f), mortar(0.16f, 0.15f, 0.14f);
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        const int row = y / 6, shifted = x + (row % 2) * 6;
        joint.at(x, y) = y % 6 == 0 || shifted % 12 == 0;
        Eigen::Vector3f r = joint.at(x, y) ? mortar : tone_a + mix[row % 16][(shifted / 12) % 16] * (tone_b - tone_a);
        r *= 1.0f + 0.03f * (2.0f * uniform() - 1.0f);
        const bool lattice = x >= kX0 && x < kX1 && y >= kY0 && y < kY1;
        const bool beam = x >= kX0 && x < kX1 && y >= kY1 && y < kBeamY1;
        const float stripe = StripeLitFraction(y, 0.1 * x, 5.0, 3.2);
        float v = beam ? 0.0f : 1.0f;
        if (lattice) v = kind == kShadowStripes ? stripe : 0.0f;
        if (lattice && kind == kBrightStripes) r *= 1.0f + 0.8f * stripe;
        true_v.at(x, y) = v;
        if (lattice || beam) layers.visibility.at(x, y) = layers.shadow_label.at(x, y) = 0.0f;
        for (int c = 0; c < 3; ++c) {
          layers.sun_shading.at(x, y, c) = sun_scale * sun[c];
          layers.sky_shading.at(x, y, c) = env_scale * env[c];
          radiance.at(x, y, c) = r[c] * (v * sun_scale * sun[c] + env_scale * env[c]);
        }
      }
    DivideReflectance(radiance, layers, &layers.reflectance);
  }

  bool InLattice(int x, int y) const { return x >= kX0 && x < kX1 && y >= kY0 && y < kY1; }
};

struct LatticeError {
  double max_abs = 0;  // over the lattice's stone (non-joint) pixels the re-solve reached (a fit >= 0)
  int reached = 0, stone = 0;
  int wrong_side = 0;  // lattice pixels on the other side of 0.5 than the truth (joints included)
};

LatticeError Score(const LatticeScene& s, const Image& v, const Image& fit) {
  LatticeError e;
  for (int y = LatticeScene::kY0; y < LatticeScene::kY1; ++y)
    for (int x = LatticeScene::kX0; x < LatticeScene::kX1; ++x) {
      e.wrong_side += (v.at(x, y) < 0.5f) != (s.true_v.at(x, y) < 0.5f);
      if (s.joint.at(x, y)) continue;
      ++e.stone;
      if (fit.empty() || fit.at(x, y) < 0.0f) continue;
      ++e.reached;
      e.max_abs = std::max(e.max_abs, std::abs(double(v.at(x, y)) - s.true_v.at(x, y)));
    }
  return e;
}

TEST(LatticeAlternation, FindsTheStripesButNotAPoleShadowOrACorner) {
  const LatticeScene scene;
  Image binary(LatticeScene::kW, LatticeScene::kH, 1);
  for (size_t p = 0; p < binary.pixel_count(); ++p) binary.values()[p] = scene.true_v.values()[p] >= 0.5f;
  const Mask all(LatticeScene::kW, LatticeScene::kH, 1, 1);
  const Mask alternating = AlternatingPixels(binary, all);
  int inner = 0, inner_hits = 0, outside_hits = 0;
  for (int y = 0; y < LatticeScene::kH; ++y)
    for (int x = 0; x < LatticeScene::kW; ++x) {
      if (scene.InLattice(x, y) && y >= LatticeScene::kY0 + 4 && y < LatticeScene::kY1 - 4) {
        ++inner;
        inner_hits += alternating.at(x, y);
      }
      if (x < LatticeScene::kX0 || x >= LatticeScene::kX1 || y < LatticeScene::kY0 - 5) outside_hits += alternating.at(x, y);
    }
  // The stripes' inner rows: all but the centres of a 1-px lit gap whose neighbours are 5 px away
  // (4 shadow px each side: 2 changes within the 9 px). Measured 188 of 192.
  EXPECT_GE(inner_hits, 0.95 * inner);
  EXPECT_EQ(outside_hits, 0);
  // A 2-px pole shadow and a shadow's corner change label at most twice along a row or column.
  Image v(40, 40, 1, 1.0f);
  for (int y = 0; y < 40; ++y) v.at(10, y) = v.at(11, y) = 0.0f;
  for (int y = 25; y < 40; ++y)
    for (int x = 25; x < 40; ++x) v.at(x, y) = 0.0f;
  const Mask none = AlternatingPixels(v, Mask(40, 40, 1, 1));
  for (uint8_t d : none.values()) EXPECT_EQ(d, 0);
  // Outside the domain nothing alternates, and the changes across a domain gap do not count.
  const Mask off = AlternatingPixels(binary, Mask(LatticeScene::kW, LatticeScene::kH, 1, 0));
  for (uint8_t d : off.values()) EXPECT_EQ(d, 0);
}

TEST(LatticeLift, RecoversTheLitGapsOfALatticeShadowOnBricks) {
  LatticeScene scene;
  const Mask covered(LatticeScene::kW, LatticeScene::kH, 1, 1);
  const RefinementResult refined = RefineLayers(scene.radiance, covered, &scene.layers);
  ASSERT_FALSE(refined.shadow_fit.empty()) << refined.message;
  const LatticeError before = Score(scene, scene.layers.visibility, refined.shadow_fit);
  const Image stage7 = scene.layers.visibility;
  const LatticeLiftResult lift = LiftLatticeShadowCap(scene.radiance, covered, refined.shadow_fit, {}, &scene.layers);
  const LatticeError after = Score(scene, scene.layers.visibility, refined.shadow_fit);
  std::printf("stage 7: %s\nlift: %s\nlattice stone px %d, reached by the re-solve %d; max |v - v_true| %.3f -> %.3f; "
              "wrong side of 0.5 %d -> %d\n", refined.message.c_str(), lift.message.c_str(), after.stone,
              after.reached, before.max_abs, after.max_abs, before.wrong_side, after.wrong_side);
  int lifted = 0, lifted_close = 0;  // lifted lattice pixels, and those within 0.25 of the truth
  for (int y = LatticeScene::kY0; y < LatticeScene::kY1; ++y)
    for (int x = LatticeScene::kX0; x < LatticeScene::kX1; ++x) {
      if (scene.layers.visibility.at(x, y) == stage7.at(x, y)) continue;
      ++lifted;
      lifted_close += std::abs(scene.layers.visibility.at(x, y) - scene.true_v.at(x, y)) < 0.25f;
    }
  std::printf("lifted %d, within 0.25 of the true v %d\n", lifted, lifted_close);
  // Measured: 308 of 440 stone px reached, 86 lifted, 84 of them within 0.25 of the true v; wrong
  // side of 0.5 218 -> 136. The rest stays as stage 7 left it: fits below 0.55, pixels the re-solve
  // does not reach, or whose fit does not alternate (max |v - v_true| 0.80 there, not lifted).
  EXPECT_GT(after.reached, after.stone / 2);
  EXPECT_GT(before.max_abs, 0.45);  // the cap: lit gaps at v_true 0.9-1 held at 0.49
  EXPECT_EQ(static_cast<size_t>(lifted), lift.lifted);
  EXPECT_GE(lifted, 50);
  EXPECT_GE(lifted_close, 0.95 * lifted);
  EXPECT_LT(after.wrong_side, 0.7 * before.wrong_side);
  // Only labelled-shadow lattice pixels moved, and only up.
  for (int y = 0; y < LatticeScene::kH; ++y)
    for (int x = 0; x < LatticeScene::kW; ++x) {
      const float v = scene.layers.visibility.at(x, y), v7 = stage7.at(x, y);
      if (scene.InLattice(x, y))
        EXPECT_GE(v, v7);
      else
        EXPECT_EQ(v, v7) << x << ", " << y;
      EXPECT_TRUE(std::isfinite(v));
      for (int c = 0; c < 3; ++c) EXPECT_TRUE(std::isfinite(scene.layers.reflectance.at(x, y, c)));
    }
}

TEST(LatticeLift, NeutralStripesOfTheSamePeriodInAShadowStayShadow) {
  // The mortar trap the other way round: under a full shadow, neutral stripes of albedo x1.8 at the
  // lattice's period. Their excess over S_env has S_env's colour, not the sun's: nothing is lifted.
  LatticeScene scene(LatticeScene::kBrightStripes);
  const Mask covered(LatticeScene::kW, LatticeScene::kH, 1, 1);
  const RefinementResult refined = RefineLayers(scene.radiance, covered, &scene.layers);
  const LatticeLiftResult lift = LiftLatticeShadowCap(scene.radiance, covered, refined.shadow_fit, {}, &scene.layers);
  int shadow = 0, lit = 0;
  for (int y = LatticeScene::kY0; y < LatticeScene::kY1; ++y)
    for (int x = LatticeScene::kX0; x < LatticeScene::kX1; ++x) {
      ++shadow;
      lit += scene.layers.visibility.at(x, y) >= 0.5f;
    }
  EXPECT_EQ(lit, 0) << lift.message << " / " << refined.message;
  EXPECT_EQ(lift.lifted, 0u) << lift.message;
  EXPECT_GT(shadow, 0);
}

TEST(LatticeLiftHardCases, NoFitOffAndBadOptions) {
  LatticeScene scene;
  const Mask covered(LatticeScene::kW, LatticeScene::kH, 1, 1);
  const Image before = scene.layers.visibility;
  const LatticeLiftResult none = LiftLatticeShadowCap(scene.radiance, covered, Image(), {}, &scene.layers);
  EXPECT_EQ(none.lifted, 0u);
  EXPECT_EQ(scene.layers.visibility.values(), before.values());
  const RefinementResult refined = RefineLayers(scene.radiance, covered, &scene.layers);
  const Image refined_v = scene.layers.visibility;
  LatticeLiftOptions off;
  off.enabled = false;
  EXPECT_EQ(LiftLatticeShadowCap(scene.radiance, covered, refined.shadow_fit, off, &scene.layers).lifted, 0u);
  EXPECT_EQ(scene.layers.visibility.values(), refined_v.values());
  LatticeLiftOptions bad;
  bad.min_fit = 0.4f;  // would call partial shadow lit
  EXPECT_THROW(LiftLatticeShadowCap(scene.radiance, covered, refined.shadow_fit, bad, &scene.layers), Error);
  bad = LatticeLiftOptions();
  bad.alternation.min_transitions = 0;
  EXPECT_THROW(LiftLatticeShadowCap(scene.radiance, covered, refined.shadow_fit, bad, &scene.layers), Error);
}

TEST(LatticeLiftHardCases, GrazingSunAndDarkCavitiesStayFinite) {
  // S_sun ≈ 0 (a grazing sun) or S_env ≈ 0 (a cavity) under the lattice: finite layers, v in [0, 1].
  for (auto [sun_scale, env_scale] : {std::pair{1e-4f, 1.0f}, {1.0f, 1e-6f}}) {
    LatticeScene scene(LatticeScene::kShadowStripes, sun_scale, env_scale);
    const Mask covered(LatticeScene::kW, LatticeScene::kH, 1, 1);
    const RefinementResult refined = RefineLayers(scene.radiance, covered, &scene.layers);
    const LatticeLiftResult lift = LiftLatticeShadowCap(scene.radiance, covered, refined.shadow_fit, {}, &scene.layers);
    for (const Image* im : {&scene.layers.reflectance, &scene.layers.visibility, &scene.layers.sky_shading})
      for (float v : im->values()) EXPECT_TRUE(std::isfinite(v)) << lift.message;
    for (float v : scene.layers.visibility.values()) EXPECT_TRUE(v >= 0.0f && v <= 1.0f);
  }
}

}  // namespace
}  // namespace sunshift
