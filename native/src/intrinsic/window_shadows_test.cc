#include "intrinsic/window_shadows.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.h"

namespace sunshift {
namespace {

// A sun-facing wall (salmon, the courtyard's) with one window: a dark back face
// (0.05, 0.06, 0.07) in the photo, x 20–33, y 12–29. The proxy closed the recess, so the layers
// call every pixel lit (v = 1) with the wall's shadings. I = A · (v·S_sun + S_env).
struct Wall {
  static constexpr int kW = 64, kH = 48;
  static constexpr int kX0 = 20, kX1 = 33, kY0 = 12, kY1 = 29;
  const float kSun[3] = {2.40f, 2.20f, 1.90f}, kEnv[3] = {0.60f, 0.66f, 0.78f};
  const float kWall[3] = {0.55f, 0.30f, 0.22f}, kBack[3] = {0.05f, 0.06f, 0.07f};
  Image rgb{kW, kH, 3, 0.0f};
  Image truth{kW, kH, 1, 1.0f};  // true visibility
  Mask valid{kW, kH, 1, 1};
  PixelLighting lighting;
  IntrinsicLayers layers;

  Wall() {
    lighting.covered.Resize(kW, kH, 1, 1);
    lighting.sun_cosine.Resize(kW, kH, 1, 0.8f);
  }
  static bool InWindow(int x, int y) { return x >= kX0 && x <= kX1 && y >= kY0 && y <= kY1; }
  // The reveal's L-shaped shadow on the back face: the top 3 rows and the left 2 columns, the
  // innermost row and column only partly covered (v = 0.3).
  void DrawRevealShadow() {
    for (int y = kY0; y <= kY1; ++y)
      for (int x = kX0; x <= kX1; ++x) {
        if (y < kY0 + 2 || x < kX0 + 1) truth.at(x, y) = 0.0f;
        else if (y == kY0 + 2 || x == kX0 + 1) truth.at(x, y) = 0.3f;
      }
  }
  void Render() {
    layers.sun_shading.Resize(kW, kH, 3);
    layers.sky_shading.Resize(kW, kH, 3);
    layers.indirect_shading.Resize(kW, kH, 3, 0.0f);
    layers.visibility.Resize(kW, kH, 1, 1.0f);
    layers.shadow_label.Resize(kW, kH, 1, 1.0f);
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        const float texture = 1.0f + 0.03f * std::sin(0.9f * x + 0.5f * y);  // a gentle render texture
        for (int c = 0; c < 3; ++c) {
          layers.sun_shading.at(x, y, c) = kSun[c];
          layers.sky_shading.at(x, y, c) = kEnv[c];
          const float albedo = (InWindow(x, y) ? kBack[c] : kWall[c]) * texture;
          rgb.at(x, y, c) = albedo * (truth.at(x, y) * kSun[c] + kEnv[c]);
        }
      }
    DivideReflectance(rgb, layers, &layers.reflectance);
  }
};

TEST(WindowShadows, FindsTheRevealShadowOnTheBackFace) {
  Wall wall;
  wall.DrawRevealShadow();
  wall.Render();
  const WindowShadowResult r = DetectWindowShadows(wall.rgb, wall.valid, wall.lighting, &wall.layers);
  EXPECT_EQ(r.windows, 1);
  EXPECT_EQ(r.used, 1);
  EXPECT_EQ(r.to_light, 0);
  int shadow = 0;
  for (int y = 0; y < Wall::kH; ++y)
    for (int x = 0; x < Wall::kW; ++x) {
      const float truth = wall.truth.at(x, y), v = wall.layers.visibility.at(x, y);
      if (truth < 0.5f) {
        ++shadow;
        EXPECT_LT(v, 0.5f) << x << "," << y;
        EXPECT_NEAR(v, truth, 0.06f) << x << "," << y;
        EXPECT_EQ(wall.layers.shadow_label.at(x, y), 0.0f);
        // R re-divided by the new S_tot: the back face's albedo again, within the texture
        EXPECT_NEAR(wall.layers.reflectance.at(x, y, 2), wall.kBack[2], 0.01f) << x << "," << y;
      } else {
        EXPECT_EQ(v, 1.0f) << x << "," << y;
        EXPECT_EQ(wall.layers.shadow_label.at(x, y), 1.0f);
      }
    }
  EXPECT_EQ(r.to_shadow, shadow);
  EXPECT_EQ(shadow, 28 + 16 + 13 + 15);  // the L: 2 rows and 1 column at v = 0, its inner row and column at 0.3
}

TEST(WindowShadows, ADarkPaintRectangleWithoutARecessStaysLit) {
  Wall wall;  // the same dark rectangle, lit all over: paint, no reveal
  wall.Render();
  const IntrinsicLayers before = wall.layers;
  const WindowShadowResult r = DetectWindowShadows(wall.rgb, wall.valid, wall.lighting, &wall.layers);
  EXPECT_EQ(r.windows, 1);  // it is found as a candidate ...
  EXPECT_EQ(r.to_shadow + r.to_light, 0);  // ... and nothing in it changes
  EXPECT_EQ(wall.layers.visibility.values(), before.visibility.values());
  EXPECT_EQ(wall.layers.shadow_label.values(), before.shadow_label.values());
  EXPECT_EQ(wall.layers.reflectance.values(), before.reflectance.values());
}

TEST(WindowShadows, RaisesBackFacePixelsLeftBelowHalfWhereThePhotoIsLit) {
  Wall wall;
  wall.DrawRevealShadow();
  wall.Render();
  // The matte left a lit patch of the back face just under 0.5 (R then too bright for its photo).
  for (int y = 20; y <= 22; ++y)
    for (int x = 26; x <= 28; ++x) wall.layers.visibility.at(x, y) = 0.45f;
  const WindowShadowResult r = DetectWindowShadows(wall.rgb, wall.valid, wall.lighting, &wall.layers);
  EXPECT_EQ(r.to_light, 9);
  for (int y = 20; y <= 22; ++y)
    for (int x = 26; x <= 28; ++x) {
      EXPECT_NEAR(wall.layers.visibility.at(x, y), 1.0f, 0.08f);  // the texture: ±3 % of I is ±0.04 of v, against the brighter half's median
      EXPECT_EQ(wall.layers.shadow_label.at(x, y), 1.0f);
    }
}

TEST(WindowShadows, AWindowWithoutALitLevelIsLeftAlone) {
  Wall wall;  // the whole wall in a cast shadow, labelled so: nothing lit to compare with
  wall.truth.Resize(Wall::kW, Wall::kH, 1, 0.0f);
  wall.Render();
  for (float& v : wall.layers.visibility.values()) v = 0.0f;
  for (float& v : wall.layers.shadow_label.values()) v = 0.0f;
  const IntrinsicLayers before = wall.layers;
  const WindowShadowResult r = DetectWindowShadows(wall.rgb, wall.valid, wall.lighting, &wall.layers);
  EXPECT_EQ(r.used, 0);
  EXPECT_EQ(r.to_shadow + r.to_light, 0);
  EXPECT_EQ(wall.layers.visibility.values(), before.visibility.values());
}

// The whole wall in a cast shadow and labelled so, but the window called lit (what a closed recess
// under a coarse proxy gives: its dark back face looks like "a dark material, lit").
void ShadowTheWallButNotTheWindow(Wall* wall) {
  wall->truth.Resize(Wall::kW, Wall::kH, 1, 0.0f);
  wall->Render();
  for (int y = 0; y < Wall::kH; ++y)
    for (int x = 0; x < Wall::kW; ++x) {
      const float v = Wall::InWindow(x, y) ? 1.0f : 0.0f;
      wall->layers.visibility.at(x, y) = v;
      wall->layers.shadow_label.at(x, y) = v;
    }
  DivideReflectance(wall->rgb, wall->layers, &wall->layers.reflectance);
}

TEST(WindowShadows, TheRimRuleShadowsAWindowWhoseRimIsInCastShadow) {
  Wall wall;
  ShadowTheWallButNotTheWindow(&wall);
  // Off: no lit level to compare with, nothing changes (session 7's rule exactly).
  const IntrinsicLayers before = wall.layers;
  WindowShadowOptions no_rim;
  no_rim.inherit_ring_shadow = false;
  WindowShadowResult r = DetectWindowShadows(wall.rgb, wall.valid, wall.lighting, &wall.layers, no_rim);
  EXPECT_EQ(r.inherited, 0);
  EXPECT_EQ(wall.layers.visibility.values(), before.visibility.values());
  EXPECT_EQ(wall.layers.reflectance.values(), before.reflectance.values());
  // On (the default): every window pixel takes the rim's v (0) and its label, and R is the back face's
  // albedo again.
  r = DetectWindowShadows(wall.rgb, wall.valid, wall.lighting, &wall.layers);
  EXPECT_EQ(r.windows, 1);
  EXPECT_EQ(r.inherited, 1);
  EXPECT_EQ(r.to_shadow, (Wall::kX1 - Wall::kX0 + 1) * (Wall::kY1 - Wall::kY0 + 1));
  EXPECT_EQ(r.to_light, 0);
  for (int y = Wall::kY0; y <= Wall::kY1; ++y)
    for (int x = Wall::kX0; x <= Wall::kX1; ++x) {
      EXPECT_EQ(wall.layers.visibility.at(x, y), 0.0f);
      EXPECT_EQ(wall.layers.shadow_label.at(x, y), 0.0f);
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(wall.layers.reflectance.at(x, y, c), wall.kBack[c], 0.004f) << x << "," << y;
    }
}

TEST(WindowShadows, TheRimRuleLeavesAWindowWhoseRimIsPartlyLit) {
  // A cast shadow's edge crosses the window: the wall left of x = 27 in shadow, labelled so. Half the
  // ring is lit, so the rim says nothing and the result is the rule without it, byte for byte.
  Wall off;
  for (int y = 0; y < Wall::kH; ++y)
    for (int x = 0; x < 27; ++x) off.truth.at(x, y) = 0.0f;
  off.Render();
  for (int y = 0; y < Wall::kH; ++y)
    for (int x = 0; x < 27; ++x) off.layers.visibility.at(x, y) = off.layers.shadow_label.at(x, y) = Wall::InWindow(x, y) ? 1.0f : 0.0f;
  DivideReflectance(off.rgb, off.layers, &off.layers.reflectance);
  Wall on = off;
  WindowShadowOptions no_rim;
  no_rim.inherit_ring_shadow = false;
  const WindowShadowResult r_off = DetectWindowShadows(off.rgb, off.valid, off.lighting, &off.layers, no_rim);
  const WindowShadowResult r_on = DetectWindowShadows(on.rgb, on.valid, on.lighting, &on.layers);
  EXPECT_EQ(r_on.inherited, 0);
  EXPECT_EQ(r_on.to_shadow, r_off.to_shadow);
  EXPECT_GT(r_on.to_shadow, 0);  // the lit-level rule still finds the window's shadowed left part
  EXPECT_EQ(on.layers.visibility.values(), off.layers.visibility.values());
  EXPECT_EQ(on.layers.reflectance.values(), off.layers.reflectance.values());
}

TEST(WindowShadows, FacingAwayAndNonFinitePixelsAreSkippedAndOutputsStayFinite) {
  Wall wall;
  wall.DrawRevealShadow();
  wall.Render();
  // A NaN photo pixel in the shadow strip, S_env = 0 (a cavity) everywhere, and the window's lower
  // bottom 2 rows facing away by the proxy: no NaN reaches the layers, and the NaN pixel is not touched.
  wall.rgb.at(25, 12, 1) = std::numeric_limits<float>::quiet_NaN();
  for (float& s : wall.layers.sky_shading.values()) s = 0.0f;
  for (int y = Wall::kY1 - 1; y <= Wall::kY1; ++y)
    for (int x = Wall::kX0; x <= Wall::kX1; ++x) wall.lighting.sun_cosine.at(x, y) = 0.0f;
  const WindowShadowResult r = DetectWindowShadows(wall.rgb, wall.valid, wall.lighting, &wall.layers);
  EXPECT_EQ(wall.layers.visibility.at(25, 12), 1.0f);
  for (int y = Wall::kY1 - 1; y <= Wall::kY1; ++y) EXPECT_EQ(wall.layers.visibility.at(Wall::kX0, y), 1.0f);
  EXPECT_GT(r.to_shadow, 60);  // the rest of the window still has its strip and a lit level
  for (float v : wall.layers.visibility.values()) EXPECT_TRUE(std::isfinite(v));
  for (float v : wall.layers.reflectance.values()) EXPECT_TRUE(std::isfinite(v));
}

TEST(WindowShadows, BadOptionsAndSizesAreRejected) {
  Wall wall;
  wall.Render();
  WindowShadowOptions bad;
  bad.darkness_ratio = 1.0;
  EXPECT_THROW(DetectWindowShadows(wall.rgb, wall.valid, wall.lighting, &wall.layers, bad), Error);
  bad = {};
  bad.max_pixels = 2;
  EXPECT_THROW(DetectWindowShadows(wall.rgb, wall.valid, wall.lighting, &wall.layers, bad), Error);
  bad = {};
  bad.min_ring_shadow = 0.0;
  EXPECT_THROW(DetectWindowShadows(wall.rgb, wall.valid, wall.lighting, &wall.layers, bad), Error);
  bad = {};
  bad.min_sun_share = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(DetectWindowShadows(wall.rgb, wall.valid, wall.lighting, &wall.layers, bad), Error);
  Mask small(8, 8, 1, 1);
  EXPECT_THROW(DetectWindowShadows(wall.rgb, small, wall.lighting, &wall.layers), InternalError);
}

}  // namespace
}  // namespace sunshift
