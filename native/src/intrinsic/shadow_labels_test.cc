#include "intrinsic/shadow_labels.h"

#include <gtest/gtest.h>

#include "testing/flat_lighting.h"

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

// Two albedos in 16-px stripes, a shadow over x in [40, 72), the proxy's shadow 4 px to the left.
// Segmenting once (SegmentViewForLabels) and labelling from it (LabelSegmentedView) must give what
// a fresh LabelViewShadows gives, with and without prior evidence: decompose's second pass relies
// on it (docs/solvers.md, session 8).
TEST(LabelSegmentedView, SegmentsComputedOnceLabelLikeAFreshCall) {
  constexpr int kW = 96, kH = 64;
  View view{"v", "", Camera(CameraModel::kPinhole, kW, kH, {60, 60, kW / 2.0, kH / 2.0}), {}};
  PixelLighting lighting = testing::FlatLighting(kW, kH, 0.8f);
  testing::BlankPhoto(&view, kW, kH);
  const Eigen::Vector3d sun(2.0, 1.8, 1.5);
  const float env[3] = {0.3f, 0.35f, 0.45f};
  const float albedo[2][3] = {{0.6f, 0.5f, 0.3f}, {0.2f, 0.3f, 0.5f}};
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const bool shadow = x >= 40 && x < 72;
      lighting.visibility.at(x, y) = x >= 36 && x < 68 ? 0.0f : 1.0f;
      const float* a = albedo[(x / 16) % 2];
      for (int c = 0; c < 3; ++c) {
        lighting.sky_shading.at(x, y, c) = env[c];
        view.image.rgb.at(x, y, c) = a[c] * ((shadow ? 0.0f : 0.8f * static_cast<float>(sun[c])) + env[c]);
      }
    }
  const VertexIrradiance irradiance;  // unused: pixel_sample_step > 0 samples the lighting maps
  const ShadowLabelOptions options;
  const size_t confident = 32 * kH;
  const ViewSegments segments = SegmentViewForLabels(view, lighting, {}, irradiance, sun, confident, options);
  ASSERT_TRUE(segments.ran) << segments.why;
  EXPECT_GT(segments.segmentation.count, 1);

  Image evidence(kW, kH, 1, -1.0f);  // the other views: shadow on x in [68, 72), light on [36, 40)
  for (int y = 0; y < kH; ++y)
    for (int x = 36; x < 72; ++x)
      if (x < 40 || x >= 68) evidence.at(x, y) = x < 40 ? 0.0f : 1.0f;
  const Image* priors[] = {nullptr, &evidence};
  std::vector<double> energies;
  for (const Image* prior : priors) {
    const ViewShadowLabels fresh = LabelViewShadows(view, lighting, {}, irradiance, sun, confident, options, prior);
    const ViewShadowLabels cached = LabelSegmentedView(segments, view, lighting, options, prior);
    ASSERT_TRUE(fresh.ran && cached.ran) << fresh.why;
    EXPECT_EQ(cached.why, fresh.why);
    EXPECT_EQ(cached.segments, fresh.segments);
    EXPECT_EQ(cached.samples, fresh.samples);
    EXPECT_EQ(cached.labelling.energy, fresh.labelling.energy);
    ASSERT_TRUE(cached.pixel_labels.SameSize(fresh.pixel_labels));
    size_t shadow = 0, light = 0;
    for (size_t p = 0; p < fresh.pixel_labels.pixel_count(); ++p) {
      EXPECT_EQ(cached.pixel_labels.values()[p], fresh.pixel_labels.values()[p]) << p;
      shadow += fresh.pixel_labels.values()[p] == 0.0f;
      light += fresh.pixel_labels.values()[p] == 1.0f;
    }
    EXPECT_GT(shadow, 0u);  // both labels present: the comparison is not between two blank images
    EXPECT_GT(light, 0u);
    energies.push_back(fresh.labelling.energy);
  }
  // The evidence reached the labelling energy (its prior term): the two paths were compared on
  // a prior that matters, not only on the proxy's.
  EXPECT_NE(energies[0], energies[1]);

  // A view without enough confident shadow is skipped, for the same reason either way.
  const ViewSegments skipped = SegmentViewForLabels(view, lighting, {}, irradiance, sun, 0, options);
  EXPECT_FALSE(skipped.ran);
  const ViewShadowLabels fresh = LabelViewShadows(view, lighting, {}, irradiance, sun, 0, options);
  const ViewShadowLabels cached = LabelSegmentedView(skipped, view, lighting, options);
  EXPECT_FALSE(cached.ran);
  EXPECT_EQ(cached.why, fresh.why);
  EXPECT_TRUE(cached.pixel_labels.empty());
}

}  // namespace
}  // namespace sunshift
