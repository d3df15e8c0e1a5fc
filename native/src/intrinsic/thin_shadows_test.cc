#include "intrinsic/thin_shadows.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>

#include "core/error.h"

namespace sunshift {
namespace {

// Paved ground under the courtyard's light (S_sun and S_env of its ground, layers and GT agree to
// 1 %): sun share s = (0.79, 0.75, 0.67). The stage-6/7 layers call every pixel lit (v = 1): a
// 1–3-px shadow whose caster the proxy dropped. I = A · (v·S_sun + S_env).
struct Ground {
  static constexpr int kW = 64, kH = 48;
  const float kSun[3] = {0.92f, 0.875f, 0.81f}, kEnv[3] = {0.24f, 0.29f, 0.40f};
  const float kPaver[3] = {0.46f, 0.43f, 0.38f};
  Image rgb{kW, kH, 3, 0.0f};
  Image truth{kW, kH, 1, 1.0f};                    // true visibility
  Image albedo_scale{kW, kH, 3, 1.0f};             // an albedo line: the paver's albedo times this
  Mask valid{kW, kH, 1, 1};
  PixelLighting lighting;
  IntrinsicLayers layers;

  Ground() {
    lighting.covered.Resize(kW, kH, 1, 1);
    lighting.sun_cosine.Resize(kW, kH, 1, 0.64f);
  }
  Eigen::Vector3f Albedo(int x, int y) const {
    const float texture = 1.0f + 0.03f * std::sin(0.7f * x + 0.4f * y);  // gentle paver texture
    return Eigen::Vector3f(kPaver[0], kPaver[1], kPaver[2]) * texture;
  }
  // Photo from `truth` and `albedo_scale`, with relative noise of this amplitude (deterministic,
  // uniform in ±amplitude·√3, i.e. standard deviation `noise`); layers as stage 7 leaves them: lit.
  void Render(float noise = 0.0f) {
    layers.sun_shading.Resize(kW, kH, 3);
    layers.sky_shading.Resize(kW, kH, 3);
    layers.indirect_shading.Resize(kW, kH, 3, 0.0f);
    layers.visibility.Resize(kW, kH, 1, 1.0f);
    layers.shadow_label.Resize(kW, kH, 1, 1.0f);
    uint32_t state = 12345u;
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        const Eigen::Vector3f a = Albedo(x, y);
        for (int c = 0; c < 3; ++c) {
          state = state * 1664525u + 1013904223u;  // LCG: the same bytes on every platform
          const float u = static_cast<float>(state >> 8) / static_cast<float>(1u << 24) * 2.0f - 1.0f;
          layers.sun_shading.at(x, y, c) = kSun[c];
          layers.sky_shading.at(x, y, c) = kEnv[c];
          rgb.at(x, y, c) = a[c] * albedo_scale.at(x, y, c) * (truth.at(x, y) * kSun[c] + kEnv[c]) *
                            (1.0f + noise * std::sqrt(3.0f) * u);
        }
      }
    DivideReflectance(rgb, layers, &layers.reflectance);
  }
  // Pole shadows: the 1-px 45° line x − y = 10 (rows 0–27, v = 0.3), and a 2-px vertical one at
  // x = 44, 45 whose pixels the shadow covers in part (v = 0.2 and 0.45: a 1.35-px-wide shadow).
  static constexpr int kDiagonal = 28, kLinePixels = kDiagonal + 2 * kH;
  void DrawPoleShadows() {
    for (int y = 0; y < kH; ++y) {
      if (y < kDiagonal) truth.at(y + 10, y) = 0.3f;
      truth.at(44, y) = 0.2f;
      truth.at(45, y) = 0.45f;
    }
  }
  // The same lines as albedo changes of neutral tint (mortar joints): each pixel as dark, in
  // luminance, as the shadow would make it.
  void DrawMortarLines() {
    const Eigen::Vector3f lum(0.2126f, 0.7152f, 0.0722f);
    for (int y = 0; y < kH; ++y)
      for (int x : {y + 10, 44, 45}) {
        if (x == y + 10 && y >= kDiagonal) continue;
        const float v = x == 44 ? 0.2f : x == 45 ? 0.45f : 0.3f;
        const Eigen::Vector3f a = Albedo(x, y);
        Eigen::Vector3f shadow, lit;
        for (int c = 0; c < 3; ++c) {
          shadow[c] = a[c] * (v * kSun[c] + kEnv[c]);
          lit[c] = a[c] * (kSun[c] + kEnv[c]);
        }
        const float rho = lum.dot(shadow) / lum.dot(lit);
        for (int c = 0; c < 3; ++c) albedo_scale.at(x, y, c) = rho;
      }
  }
  int LinePixels() const {
    int n = 0;
    for (float v : truth.values()) n += v < 0.5f;
    return n;
  }
};

TEST(ThinShadows, FindsThinPartialPoleShadowsWithTheirVisibility) {
  Ground g;
  g.DrawPoleShadows();
  g.Render();
  const ThinShadowResult out = DetectThinShadows(g.rgb, g.valid, g.lighting, &g.layers);
  EXPECT_EQ(g.LinePixels(), Ground::kLinePixels);
  EXPECT_EQ(out.found, Ground::kLinePixels) << out.message;
  double max_v_error = 0, max_r_error = 0;
  for (int y = 0; y < Ground::kH; ++y)
    for (int x = 0; x < Ground::kW; ++x) {
      const float truth = g.truth.at(x, y);
      if (truth < 0.5f) {
        EXPECT_EQ(g.layers.shadow_label.at(x, y), 0.0f) << x << "," << y;
        max_v_error = std::max(max_v_error, std::abs(static_cast<double>(g.layers.visibility.at(x, y) - truth)));
        for (int c = 0; c < 3; ++c)
          max_r_error = std::max(max_r_error, std::abs(g.layers.reflectance.at(x, y, c) / g.Albedo(x, y)[c] - 1.0));
      } else {
        EXPECT_EQ(g.layers.shadow_label.at(x, y), 1.0f) << x << "," << y;
        EXPECT_EQ(g.layers.visibility.at(x, y), 1.0f) << x << "," << y;
      }
    }
  // The references are 2 px away on a ±3 % texture: the reference is off by up to ~3 %, v by that
  // over the sun share (~0.04), R by S_sun·Δv / S_tot (up to ~8 % at v = 0.2). With v = 0 written
  // instead, R would be 1.4–2.7 times too bright.
  EXPECT_LT(max_v_error, 0.05);
  EXPECT_LT(max_r_error, 0.10);
  EXPECT_NEAR(out.mean_visibility, (Ground::kDiagonal * 0.3 + Ground::kH * (0.2 + 0.45)) / Ground::kLinePixels, 0.02);
}

TEST(ThinShadows, AMortarLineOfTheSameDarknessAndShapeIsNotAShadow) {
  Ground g;
  g.DrawMortarLines();
  g.Render();
  const IntrinsicLayers before = g.layers;
  const ThinShadowResult out = DetectThinShadows(g.rgb, g.valid, g.lighting, &g.layers);
  EXPECT_EQ(out.found, 0) << out.message;
  EXPECT_GT(out.candidates, Ground::kW * Ground::kH / 2);
  EXPECT_EQ(g.layers.visibility.values(), before.visibility.values());
  EXPECT_EQ(g.layers.shadow_label.values(), before.shadow_label.values());
  EXPECT_EQ(g.layers.reflectance.values(), before.reflectance.values());
}

TEST(ThinShadows, AFaceTurnedFromTheSunBesideABrighterOneIsNotAShadow) {
  // A box's side face (cosine 0.3) below its top face (0.87), no shadow anywhere: across the
  // edge the side's pixels are darker than the mean of a top and a side reference, with the
  // colour of lost sunlight. The proxy's cosines tell the references apart.
  Ground g;
  const float l_sun[3] = {g.kSun[0] / 0.64f, g.kSun[1] / 0.64f, g.kSun[2] / 0.64f};
  g.Render();
  for (int y = 0; y < Ground::kH; ++y)
    for (int x = 0; x < Ground::kW; ++x) {
      const float cosine = y < 20 ? 0.87f : 0.3f;
      g.lighting.sun_cosine.at(x, y) = cosine;
      const Eigen::Vector3f a = g.Albedo(x, y);
      for (int c = 0; c < 3; ++c) {
        g.layers.sun_shading.at(x, y, c) = l_sun[c] * cosine;
        g.rgb.at(x, y, c) = a[c] * (l_sun[c] * cosine + g.kEnv[c]);
      }
    }
  DivideReflectance(g.rgb, g.layers, &g.layers.reflectance);
  const ThinShadowResult out = DetectThinShadows(g.rgb, g.valid, g.lighting, &g.layers);
  EXPECT_EQ(out.found, 0) << out.message;
  EXPECT_GT(out.candidates, Ground::kW * Ground::kH / 2);
}

TEST(ThinShadows, PhotoNoiseOfOnePercent) {
  // σ = 1 % per channel (more than the courtyard's renders): the shadows are still found, mortar
  // lines and plain paving are not taken for shadow.
  {
    Ground g;
    g.DrawPoleShadows();
    g.Render(0.01f);
    const ThinShadowResult out = DetectThinShadows(g.rgb, g.valid, g.lighting, &g.layers);
    int right = 0;
    for (size_t p = 0; p < g.truth.pixel_count(); ++p)
      right += g.truth.values()[p] < 0.5f && g.layers.shadow_label.values()[p] == 0.0f;
    EXPECT_GE(right, 0.8 * g.LinePixels()) << out.message;
    EXPECT_LE(out.found - right, 0) << out.message;
    for (float v : g.layers.visibility.values()) EXPECT_TRUE(std::isfinite(v) && v >= 0.0f && v <= 1.0f);
  }
  {
    Ground g;
    g.DrawMortarLines();
    g.Render(0.01f);
    const ThinShadowResult out = DetectThinShadows(g.rgb, g.valid, g.lighting, &g.layers);
    EXPECT_LE(out.found, 0.05 * Ground::kLinePixels) << out.message;
  }
}

TEST(ThinShadows, SaturatedAndNonFinitePixelsAreSkipped) {
  Ground g;
  g.DrawPoleShadows();
  g.Render();
  // Clipped pixels (valid = 0) on the vertical line, and a NaN / Inf photo beside the diagonal.
  for (int y = 0; y < 10; ++y) g.valid.at(44, y) = 0;
  g.rgb.at(30, 20, 1) = std::numeric_limits<float>::quiet_NaN();
  g.rgb.at(20, 10, 0) = std::numeric_limits<float>::infinity();
  const ThinShadowResult out = DetectThinShadows(g.rgb, g.valid, g.lighting, &g.layers);
  for (int y = 0; y < 10; ++y) EXPECT_EQ(g.layers.shadow_label.at(44, y), 1.0f);
  EXPECT_EQ(g.layers.shadow_label.at(30, 20), 1.0f);
  EXPECT_EQ(g.layers.shadow_label.at(20, 10), 1.0f);
  for (float v : g.layers.visibility.values()) EXPECT_TRUE(std::isfinite(v));
  for (float r : g.layers.reflectance.values()) EXPECT_TRUE(std::isfinite(r));
  EXPECT_GT(out.found, g.LinePixels() - 10 - 2 * 5);  // the rest of the lines is still found
}

TEST(ThinShadows, WithoutSunThereIsNothingToTest) {
  Ground g;
  g.DrawPoleShadows();
  g.Render();
  for (float& s : g.layers.sun_shading.values()) s = 0.0f;  // e.g. every pixel faces away
  const IntrinsicLayers before = g.layers;
  ThinShadowResult out = DetectThinShadows(g.rgb, g.valid, g.lighting, &g.layers);
  EXPECT_EQ(out.candidates, 0);
  EXPECT_EQ(out.found, 0);
  EXPECT_EQ(out.mean_visibility, 0.0);
  EXPECT_EQ(g.layers.visibility.values(), before.visibility.values());
  // The proxy's cosine says attached shadow: no candidate either.
  Ground h;
  h.DrawPoleShadows();
  h.Render();
  for (float& c : h.lighting.sun_cosine.values()) c = 0.0f;
  out = DetectThinShadows(h.rgb, h.valid, h.lighting, &h.layers);
  EXPECT_EQ(out.candidates, 0);
  EXPECT_EQ(out.found, 0);
}

TEST(ThinShadows, RejectsBadOptionsAndSizes) {
  Ground g;
  g.Render();
  ThinShadowOptions bad;
  bad.reference_offset_px = 0;
  EXPECT_THROW(DetectThinShadows(g.rgb, g.valid, g.lighting, &g.layers, bad), Error);
  bad = {};
  bad.colour_fit_ratio = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(DetectThinShadows(g.rgb, g.valid, g.lighting, &g.layers, bad), Error);
  bad = {};
  bad.max_visibility = 1.5;
  EXPECT_THROW(DetectThinShadows(g.rgb, g.valid, g.lighting, &g.layers, bad), Error);
  Mask small(Ground::kW - 1, Ground::kH, 1, 1);
  EXPECT_THROW(DetectThinShadows(g.rgb, small, g.lighting, &g.layers), InternalError);
}

}  // namespace
}  // namespace sunshift
