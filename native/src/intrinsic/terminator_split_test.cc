#include "intrinsic/terminator_split.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.h"

namespace sunshift {
namespace {

// A vertical post, 4 px wide (columns 10-13), in front of a grey wall (another chromaticity):
// I = A · (v · L_sun · cos + S_env), with S_env of the sun's colour so that a material's lit and
// shadowed pixels share one chromaticity (the split's same-material test). Columns 10-11 are the post's
// lit face (cos 0.8), 12-13 its attached face. The proxy fattens the post and puts its terminator
// one pixel early: columns 11-14 face away by the proxy (cos 0), and the labels followed it, so
// column 11 (really lit) is labelled shadow, and so is column 14 (wall, lit, facing away by the proxy).
struct Post {
  static constexpr int kW = 24, kH = 16;
  Image rgb{kW, kH, 3, 0.0f}, labels{kW, kH, 1, 1.0f}, cosine{kW, kH, 1, 0.6f};
  Image truth{kW, kH, 1, 1.0f};  // true visibility
  Mask mask{kW, kH, 1, 1};
  const float kSun[3] = {1.4f, 1.3f, 1.1f}, kEnv[3] = {0.35f, 0.325f, 0.275f};
  const float kWood[3] = {0.45f, 0.3f, 0.18f}, kWall[3] = {0.5f, 0.5f, 0.5f};

  Post() {
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        const bool post = x >= 10 && x <= 13, attached = x >= 12 && x <= 13;
        const float true_cos = post ? (attached ? 0.0f : 0.8f) : 0.6f;
        truth.at(x, y) = attached ? 0.0f : 1.0f;
        const float texture = 1.0f + 0.04f * std::sin(1.3f * x + 2.1f * y);  // ±4 % grain
        for (int c = 0; c < 3; ++c) {
          const float albedo = (post ? kWood[c] : kWall[c]) * texture;
          rgb.at(x, y, c) = albedo * (truth.at(x, y) * kSun[c] * true_cos + kEnv[c]);
        }
        if (x >= 11 && x <= 14) cosine.at(x, y) = 0.0f;  // the proxy's fattened, shifted terminator
        if (x >= 11 && x <= 14) labels.at(x, y) = 0.0f;
      }
  }
};

TEST(SplitAtPhotoTerminator, SplitsAFattenedPostWhereThePhotoSplitsIt) {
  Post post;
  const TerminatorSplitResult out = SplitAtPhotoTerminator(post.rgb, post.mask, post.labels, post.cosine);
  for (int y = 0; y < Post::kH; ++y) {
    EXPECT_EQ(out.pixel_labels.at(10, y), 1.0f) << "lit face, labelled light, y " << y;
    EXPECT_EQ(out.pixel_labels.at(11, y), 1.0f) << "lit face the proxy turned away, y " << y;
    EXPECT_EQ(out.pixel_labels.at(12, y), 0.0f) << "attached face, y " << y;
    EXPECT_EQ(out.pixel_labels.at(13, y), 0.0f) << "attached face, y " << y;
    // The wall pixel the proxy covers: its same-material "shadow" references are its own column,
    // at the lit level like the lit wall beside it. No contrast, no decision: kept.
    EXPECT_EQ(out.pixel_labels.at(14, y), 0.0f) << "y " << y;
  }
  EXPECT_EQ(out.candidates, 4 * Post::kH);
  EXPECT_EQ(out.to_light, Post::kH);
  EXPECT_EQ(out.with_references, 3 * Post::kH);  // columns 11-13: post shadow and lit post within 3 px
}

TEST(SplitAtPhotoTerminator, APenumbraPixelIsLitFromHalfTheSunOn) {
  // A cast-shadow edge on a sun-facing plane next to a facing-away strip (the zone): columns 0-7
  // shadow, 8 at v = 0.3, 9 at v = 0.7, 10- lit; 8 and 9 labelled shadow. v ≥ ½ is "lit".
  const int w = 20, h = 10;
  Image rgb(w, h, 3), labels(w, h, 1, 1.0f), cosine(w, h, 1, 0.7f);
  Mask mask(w, h, 1, 1);
  const float sun[3] = {1.4f, 1.3f, 1.1f}, env[3] = {0.35f, 0.325f, 0.275f}, albedo[3] = {0.4f, 0.35f, 0.3f};
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float v = x < 8 ? 0.0f : x == 8 ? 0.3f : x == 9 ? 0.7f : 1.0f;
      for (int c = 0; c < 3; ++c) rgb.at(x, y, c) = albedo[c] * (v * sun[c] * 0.7f + env[c]);
      if (x <= 9) labels.at(x, y) = 0.0f;
      if (y == 0) cosine.at(x, y) = 0.0f;  // a facing-away strip along the top: every pixel in the zone
    }
  const TerminatorSplitResult out = SplitAtPhotoTerminator(rgb, mask, labels, cosine);
  for (int y = 1; y < h; ++y) {
    EXPECT_EQ(out.pixel_labels.at(8, y), 0.0f) << "v 0.3, y " << y;
    EXPECT_EQ(out.pixel_labels.at(9, y), 1.0f) << "v 0.7, y " << y;
    EXPECT_EQ(out.pixel_labels.at(5, y), 0.0f) << "umbra, y " << y;
  }
  // Outside the zone nothing changes: the same scene without a facing-away pixel.
  const TerminatorSplitResult none = SplitAtPhotoTerminator(rgb, mask, labels, Image(w, h, 1, 0.7f));
  EXPECT_EQ(none.candidates, 0);
  EXPECT_EQ(none.to_light, 0);
  for (size_t p = 0; p < labels.pixel_count(); ++p) EXPECT_EQ(none.pixel_labels.values()[p], labels.values()[p]);
}

TEST(SplitAtPhotoTerminator, HardCasesKeepTheLabelsAndStayFinite) {
  Post post;
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  // Non-finite photo pixels and cosines: neither changed nor used as references.
  post.rgb.at(11, 3, 0) = nan;
  post.rgb.at(10, 5, 1) = inf;
  post.cosine.at(11, 7) = nan;
  TerminatorSplitResult out = SplitAtPhotoTerminator(post.rgb, post.mask, post.labels, post.cosine);
  EXPECT_EQ(out.pixel_labels.at(11, 3), 0.0f);
  EXPECT_EQ(out.pixel_labels.at(11, 7), 0.0f);
  EXPECT_EQ(out.pixel_labels.at(11, 4), 1.0f);
  for (float v : out.pixel_labels.values()) EXPECT_TRUE(v == 0.0f || v == 1.0f);

  // All shadow: no lit reference anywhere, nothing changes.
  Post dark;
  dark.labels = Image(Post::kW, Post::kH, 1, 0.0f);
  out = SplitAtPhotoTerminator(dark.rgb, dark.mask, dark.labels, dark.cosine);
  EXPECT_EQ(out.to_light, 0);
  EXPECT_EQ(out.with_references, 0);

  // A black photo (I_l = I_s = 0): no contrast, no decision.
  out = SplitAtPhotoTerminator(Image(Post::kW, Post::kH, 3, 0.0f), post.mask, post.labels, post.cosine);
  EXPECT_EQ(out.to_light, 0);
  EXPECT_EQ(out.with_references, 0);

  // Unlabelled (0.5) and masked-out pixels are left alone.
  Post half;
  for (int y = 0; y < Post::kH; ++y) half.labels.at(11, y) = 0.5f, half.mask.at(10, y) = 0;
  out = SplitAtPhotoTerminator(half.rgb, half.mask, half.labels, half.cosine);
  for (int y = 0; y < Post::kH; ++y) EXPECT_EQ(out.pixel_labels.at(11, y), 0.5f);
  EXPECT_EQ(out.to_light, 0);  // column 10, the lit reference, is masked out

  // An empty image.
  out = SplitAtPhotoTerminator(Image(0, 0, 3), Mask(0, 0, 1), Image(0, 0, 1), Image(0, 0, 1));
  EXPECT_EQ(out.candidates, 0);
}

TEST(SplitAtPhotoTerminator, RejectsBadOptionsAndSizes) {
  Post post;
  TerminatorSplitOptions bad;
  bad.reference_radius_px = 0;
  EXPECT_THROW(SplitAtPhotoTerminator(post.rgb, post.mask, post.labels, post.cosine, bad), Error);
  bad = {};
  bad.min_contrast = 0.5;
  EXPECT_THROW(SplitAtPhotoTerminator(post.rgb, post.mask, post.labels, post.cosine, bad), Error);
  bad = {};
  bad.chroma_tolerance = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(SplitAtPhotoTerminator(post.rgb, post.mask, post.labels, post.cosine, bad), Error);
  EXPECT_THROW(SplitAtPhotoTerminator(post.rgb, post.mask, Image(3, 3, 1), post.cosine), InternalError);
}

}  // namespace
}  // namespace sunshift
