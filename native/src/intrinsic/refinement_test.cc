#include "intrinsic/refinement.h"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace sunshift
