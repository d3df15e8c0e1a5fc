#include "intrinsic/pixel_refine.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.h"

namespace sunshift {
namespace {

// A textured plane of one material under a yellowish sun and a bluish sky: I = A · (v·S_sun + S_env).
struct Plane {
  static constexpr int kW = 40, kH = 30;
  Image rgb{kW, kH, 3, 0.0f}, env{kW, kH, 3, 0.0f}, sun{kW, kH, 3, 0.0f};
  Image truth{kW, kH, 1, 1.0f};  // true visibility
  const float kSun[3] = {2.0f, 1.8f, 1.5f}, kEnv[3] = {0.3f, 0.35f, 0.45f}, kAlbedo[3] = {0.5f, 0.4f, 0.3f};

  Eigen::Vector3f Albedo(int x, int y) const {
    const float texture = 1.0f + 0.08f * std::sin(1.7f * x + 0.9f * y);  // ±8 %: brick-like variation
    return Eigen::Vector3f(kAlbedo[0], kAlbedo[1], kAlbedo[2]) * texture;
  }
  // Renders the photo from `truth`, with `albedo` overriding the material where given.
  void Render(const Image* albedo = nullptr) {
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        const Eigen::Vector3f a = albedo ? Eigen::Vector3f(albedo->pixel(x, y)) : Albedo(x, y);
        for (int c = 0; c < 3; ++c) {
          env.at(x, y, c) = kEnv[c];
          sun.at(x, y, c) = kSun[c];
          rgb.at(x, y, c) = a[c] * (truth.at(x, y) * kSun[c] + kEnv[c]);
        }
      }
  }
};

Segmentation OneSegment(int w, int h) {
  Segmentation s;
  s.labels.Resize(w, h, 1, 0);
  s.count = 1;
  return s;
}

int Disagreements(const Image& labels, const Image& truth) {
  int wrong = 0;
  for (size_t p = 0; p < truth.pixel_count(); ++p) wrong += (labels.values()[p] < 0.5f) != (truth.values()[p] < 0.5f);
  return wrong;
}

TEST(RefinePixelLabels, RecoversATwoPixelShadowInsideALitSegment) {
  // A pole's shadow, 2 px wide, crosses the plane; the one segment is labelled light (a superpixel
  // cannot follow it). R_0 of the shadow pixels equals the segment's lit reflectance: shadow.
  Plane plane;
  for (int y = 0; y < Plane::kH; ++y) plane.truth.at(20, y) = plane.truth.at(21, y) = 0.0f;
  plane.Render();
  const Image segment_labels(Plane::kW, Plane::kH, 1, 1.0f);
  const PixelRefineResult out =
      RefinePixelLabels(plane.rgb, OneSegment(Plane::kW, Plane::kH), segment_labels, plane.env, plane.sun);
  EXPECT_EQ(Disagreements(segment_labels, plane.truth), 2 * Plane::kH);
  EXPECT_EQ(Disagreements(out.pixel_labels, plane.truth), 0);
  EXPECT_EQ(out.to_shadow, 2 * Plane::kH);
  EXPECT_EQ(out.to_light, 0);
  EXPECT_EQ(out.nodes, Plane::kW * Plane::kH);
  EXPECT_TRUE(std::isfinite(out.energy));
}

TEST(RefinePixelLabels, AColouredStripeIsAMaterialEdgeNotAShadow) {
  // Same geometry, but the stripe is a red paint line in full sun: neither hypothesis matches the
  // plane's reflectance, so the segment's label stands.
  Plane plane;
  Image albedo(Plane::kW, Plane::kH, 3, 0.0f);
  for (int y = 0; y < Plane::kH; ++y)
    for (int x = 0; x < Plane::kW; ++x) {
      const Eigen::Vector3f a = (x == 20 || x == 21) ? Eigen::Vector3f(0.5f, 0.1f, 0.1f) : plane.Albedo(x, y);
      for (int c = 0; c < 3; ++c) albedo.at(x, y, c) = a[c];
    }
  plane.Render(&albedo);
  const Image segment_labels(Plane::kW, Plane::kH, 1, 1.0f);
  const PixelRefineResult out =
      RefinePixelLabels(plane.rgb, OneSegment(Plane::kW, Plane::kH), segment_labels, plane.env, plane.sun);
  EXPECT_EQ(Disagreements(out.pixel_labels, plane.truth), 0);
  EXPECT_EQ(out.to_shadow + out.to_light, 0);
}

TEST(RefinePixelLabels, CorrectsSegmentBoundariesOffByOnePixel) {
  // Shadow on x < 20 (top half) and x < 24 (bottom half); the segments split at x = 21 and x = 23:
  // the top's column 20 is lit but in the shadow segment, the bottom's column 23 is in shadow but in
  // the lit segment.
  Plane plane;
  Segmentation segments;
  segments.labels.Resize(Plane::kW, Plane::kH, 1, 0);
  segments.count = 4;
  Image segment_labels(Plane::kW, Plane::kH, 1, 1.0f);
  for (int y = 0; y < Plane::kH; ++y)
    for (int x = 0; x < Plane::kW; ++x) {
      const bool top = y < Plane::kH / 2;
      plane.truth.at(x, y) = x < (top ? 20 : 24) ? 0.0f : 1.0f;
      const bool shadow_segment = x < (top ? 21 : 23);
      segments.labels.at(x, y) = (top ? 0 : 2) + (shadow_segment ? 0 : 1);
      segment_labels.at(x, y) = shadow_segment ? 0.0f : 1.0f;
    }
  plane.Render();
  const PixelRefineResult out = RefinePixelLabels(plane.rgb, segments, segment_labels, plane.env, plane.sun);
  EXPECT_EQ(Disagreements(segment_labels, plane.truth), Plane::kH);
  EXPECT_EQ(Disagreements(out.pixel_labels, plane.truth), 0);
  EXPECT_EQ(out.to_light, Plane::kH / 2);
  EXPECT_EQ(out.to_shadow, Plane::kH / 2);
}

TEST(RefinePixelLabels, WithoutEvidenceOrInputTheLabelsStand) {
  Plane plane;
  for (int y = 0; y < Plane::kH; ++y) plane.truth.at(20, y) = 0.0f;
  plane.Render();
  // Facing away from the sun (S_sun = 0): R_0 = R_1, no evidence; the segment label stands.
  Image no_sun(Plane::kW, Plane::kH, 3, 0.0f);
  Image segment_labels(Plane::kW, Plane::kH, 1, 1.0f);
  PixelRefineResult out =
      RefinePixelLabels(plane.rgb, OneSegment(Plane::kW, Plane::kH), segment_labels, plane.env, no_sun);
  EXPECT_EQ(out.to_shadow + out.to_light, 0);
  // Unlabelled, excluded, non-finite and cavity (S_env = 0) pixels keep their input label.
  Segmentation segments = OneSegment(Plane::kW, Plane::kH);
  segment_labels.at(20, 0) = 0.5f;
  segments.labels.at(20, 1) = -1;
  plane.rgb.at(20, 2, 1) = std::numeric_limits<float>::quiet_NaN();
  for (int c = 0; c < 3; ++c) plane.env.at(20, 3, c) = 0.0f;
  out = RefinePixelLabels(plane.rgb, segments, segment_labels, plane.env, plane.sun);
  EXPECT_EQ(out.pixel_labels.at(20, 0), 0.5f);
  for (int y = 1; y <= 3; ++y) EXPECT_EQ(out.pixel_labels.at(20, y), 1.0f) << y;
  for (int y = 4; y < Plane::kH; ++y) EXPECT_EQ(out.pixel_labels.at(20, y), 0.0f) << y;
  EXPECT_EQ(out.nodes, Plane::kW * Plane::kH - 4);
  // Nothing labelled: nothing to do.
  out = RefinePixelLabels(plane.rgb, segments, Image(Plane::kW, Plane::kH, 1, 0.5f), plane.env, plane.sun);
  EXPECT_EQ(out.nodes, 0);
  EXPECT_EQ(out.pixel_labels.at(5, 5), 0.5f);
}

TEST(RefinePixelLabels, BadOptionsAndSizesThrow) {
  Plane plane;
  plane.Render();
  const Image labels(Plane::kW, Plane::kH, 1, 1.0f);
  const Segmentation segments = OneSegment(Plane::kW, Plane::kH);
  PixelRefineOptions bad;
  bad.contrast_sigma = 0;
  EXPECT_THROW(RefinePixelLabels(plane.rgb, segments, labels, plane.env, plane.sun, bad), Error);
  bad = PixelRefineOptions();
  bad.reference_radius_px = -1;
  EXPECT_THROW(RefinePixelLabels(plane.rgb, segments, labels, plane.env, plane.sun, bad), Error);
  EXPECT_THROW(RefinePixelLabels(plane.rgb, segments, Image(3, 3, 1, 1.0f), plane.env, plane.sun), InternalError);
}

}  // namespace
}  // namespace sunshift
