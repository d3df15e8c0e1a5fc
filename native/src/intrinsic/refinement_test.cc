#include "intrinsic/refinement.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>

namespace sunshift {
namespace {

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
  layers.sun_shading.Resize(w, h, 3);
  layers.sky_shading.Resize(w, h, 3);
  layers.indirect_shading.Resize(w, h, 3, 0.0f);
  layers.visibility.Resize(w, h, 1);
  layers.shadow_label.Resize(w, h, 1, 0.5f);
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
    layers.sun_shading.Resize(w, h, 3);
    layers.sky_shading.Resize(w, h, 3);
    layers.indirect_shading.Resize(w, h, 3, 0.0f);
    layers.visibility.Resize(w, h, 1);
    layers.shadow_label.Resize(w, h, 1, 0.5f);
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
  for (size_t i = 0; i < labels.values().size(); ++i)
    if (labels.values()[i] <= 0.0f) EXPECT_LT(scene.layers.visibility.values()[i], 0.5f);  // still shadow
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

}  // namespace
}  // namespace sunshift
