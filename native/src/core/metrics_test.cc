#include "core/metrics.h"

#include <gtest/gtest.h>

#include <random>

namespace sunshift {
namespace {

Image Random(int w, int h, int c, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.05f, 1.0f);
  Image image(w, h, c);
  for (float& v : image.values()) v = u(rng);
  return image;
}

Mask All(int w, int h) { return Mask(w, h, 1, 1); }

TEST(Lmse, PerfectIsZeroAndZeroIsOne) {
  const Image truth = Random(57, 43, 3, 1);
  EXPECT_NEAR(Lmse(truth, truth, All(57, 43)), 0.0, 1e-12);
  EXPECT_NEAR(Lmse(Image(57, 43, 3), truth, All(57, 43)), 1.0, 1e-12);
}

TEST(Lmse, IsScaleInvariantPerWindow) {
  const Image truth = Random(40, 40, 1, 2);
  Image scaled = truth;
  for (float& v : scaled.values()) v *= 3.7f;
  EXPECT_NEAR(Lmse(scaled, truth, All(40, 40)), 0.0, 1e-10);
  // A wrong estimate stays wrong whatever its scale.
  const Image other = Random(40, 40, 1, 3);
  Image other_scaled = other;
  for (float& v : other_scaled.values()) v *= 0.2f;
  EXPECT_GT(Lmse(other, truth, All(40, 40)), 0.01);
  EXPECT_NEAR(Lmse(other, truth, All(40, 40)), Lmse(other_scaled, truth, All(40, 40)), 1e-7);  // float inputs
}

TEST(Lmse, HandComputedSingleWindow) {
  // One 2x1 window: g = (1, 2), e = (1, 1): α = 3/2, error = (1-1.5)² + (2-1.5)² = 0.5, Σg² = 5.
  Image g(2, 1, 1), e(2, 1, 1, 1.0f);
  g.at(0, 0) = 1;
  g.at(1, 0) = 2;
  EXPECT_NEAR(Lmse(e, g, All(2, 1), {20, 10}), 0.5 / 5.0, 1e-12);
}

TEST(Lmse, MaskedPixelsDoNotCount) {
  const Image truth = Random(30, 30, 1, 4);
  Image estimate = truth;
  Mask mask = All(30, 30);
  for (int x = 0; x < 30; ++x) {
    estimate.at(x, 5) = 100.0f;  // garbage where the mask excludes
    mask.at(x, 5) = 0;
  }
  EXPECT_NEAR(Lmse(estimate, truth, mask), 0.0, 1e-12);
}

TEST(ScaleInvariantMse, HandComputed) {
  Image g(2, 1, 1), e(2, 1, 1, 1.0f);
  g.at(0, 0) = 1;
  g.at(1, 0) = 2;
  EXPECT_NEAR(ScaleInvariantMse(e, g, All(2, 1)), 0.25, 1e-12);  // 0.5 error over 2 pixels
  Image g2 = g;
  for (float& v : g2.values()) v *= 4.0f;
  EXPECT_NEAR(ScaleInvariantMse(g, g2, All(2, 1)), 0.0, 1e-12);
}

TEST(ScoreMasks, KnownPair) {
  // 10 pixels: truth positives 0..3, predicted positives 2..6 -> TP 2, FP 3, FN 2, TN 3.
  Mask truth(10, 1, 1, 0), predicted(10, 1, 1, 0);
  for (int i = 0; i < 4; ++i) truth.at(i, 0) = 1;
  for (int i = 2; i < 7; ++i) predicted.at(i, 0) = 1;
  const MaskScores s = ScoreMasks(predicted, truth, All(10, 1));
  EXPECT_EQ(s.true_positive, 2u);
  EXPECT_EQ(s.false_positive, 3u);
  EXPECT_EQ(s.false_negative, 2u);
  EXPECT_EQ(s.true_negative, 3u);
  EXPECT_DOUBLE_EQ(s.precision, 0.4);
  EXPECT_DOUBLE_EQ(s.recall, 0.5);
  EXPECT_DOUBLE_EQ(s.f1, 2 * 0.4 * 0.5 / 0.9);
  EXPECT_DOUBLE_EQ(s.iou, 2.0 / 7.0);
}

TEST(ScoreMasks, EmptyCases) {
  const Mask none(4, 1, 1, 0), all(4, 1, 1, 1);
  EXPECT_DOUBLE_EQ(ScoreMasks(none, none, all).f1, 1.0);  // nothing to find, nothing found
  EXPECT_DOUBLE_EQ(ScoreMasks(none, all, all).f1, 0.0);
  EXPECT_DOUBLE_EQ(ScoreMasks(all, none, all).precision, 0.0);
}

TEST(Psnr, KnownValues) {
  Image g(4, 1, 1, 0.5f), e(4, 1, 1, 0.6f);
  EXPECT_NEAR(Psnr(e, g, All(4, 1), false), 20.0, 1e-4);  // MSE 0.01 -> 20 dB (0.6f - 0.5f is not exactly 0.1)
  EXPECT_DOUBLE_EQ(Psnr(g, g, All(4, 1), false), 100.0);
  Image gs(1, 1, 1, 0.2158605f), es(1, 1, 1, 0.0f);  // sRGB 128/255 against black
  EXPECT_NEAR(Psnr(es, gs, All(1, 1), true), -20.0 * std::log10(128.0 / 255.0), 1e-3);
}

TEST(CompareColors, RelativeAndAngle) {
  const ColorError same_hue = CompareColors({2, 2, 2}, {1, 1, 1});
  EXPECT_NEAR(same_hue.relative, 1.0, 1e-12);
  EXPECT_NEAR(same_hue.angle_deg, 0.0, 1e-6);
  EXPECT_NEAR(CompareColors({1, 0, 0}, {0, 1, 0}).angle_deg, 90.0, 1e-9);
  EXPECT_NEAR(CompareColors({1.05, 1, 1}, {1, 1, 1}).relative, 0.05 / std::sqrt(3.0), 1e-12);
}

}  // namespace
}  // namespace sunshift
