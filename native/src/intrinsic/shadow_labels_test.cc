#include "intrinsic/shadow_labels.h"

#include <gtest/gtest.h>

namespace sunshift {
namespace {

// Three views see vertex 0 (lit, lit, shadow) and vertex 1 (only view 0); view 2 faces vertex 0
// away from the sun in one test. Each view's fused value is the OTHER views' shadow fraction.
TEST(FuseLabels, LeaveOneOutVotesAtTheVertexPixels) {
  std::vector<std::vector<ViewSample>> samples(3);
  std::vector<Image> labels(3, Image(4, 4, 1, 1.0f));
  std::vector<PixelLighting> lighting(3);
  for (auto& l : lighting) l.sun_cosine.Resize(4, 4, 1, 1.0f);
  for (int k = 0; k < 3; ++k) samples[k].push_back({0, Eigen::Vector2f(1.5f, 1.5f)});
  samples[0].push_back({1, Eigen::Vector2f(3.2f, 0.1f)});
  labels[2].at(1, 1) = 0.0f;  // view 2 sees vertex 0 in shadow
  std::vector<const PixelLighting*> pointers = {&lighting[0], &lighting[1], &lighting[2]};
  std::vector<Image> fused = FuseLabelsAcrossViews(samples, labels, pointers, 2);
  ASSERT_EQ(fused.size(), 3u);
  EXPECT_FLOAT_EQ(fused[0].at(1, 1), 0.5f);  // views 1 (lit) and 2 (shadow)
  EXPECT_FLOAT_EQ(fused[1].at(1, 1), 0.5f);
  EXPECT_FLOAT_EQ(fused[2].at(1, 1), 0.0f);  // views 0 and 1: lit
  EXPECT_FLOAT_EQ(fused[0].at(3, 0), -1.0f);  // vertex 1: no other view voted
  EXPECT_FLOAT_EQ(fused[0].at(0, 0), -1.0f);  // no vertex there
  // Attached shadow (n·ω <= 0) and unlabelled (0.5) pixels do not vote.
  lighting[2].sun_cosine.at(1, 1) = 0.0f;
  labels[1].at(1, 1) = 0.5f;
  fused = FuseLabelsAcrossViews(samples, labels, pointers, 2);
  EXPECT_FLOAT_EQ(fused[0].at(1, 1), -1.0f);
  EXPECT_FLOAT_EQ(fused[1].at(1, 1), 0.0f);  // only view 0 votes: lit
}

}  // namespace
}  // namespace sunshift
