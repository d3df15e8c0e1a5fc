#include "intrinsic/multiview_vote.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.h"
#include "testing/look_at.h"

namespace sunshift {
namespace {

using testing::LookAt;

// The ground square [-2, 2]^2 at z = 0, plus (optionally) a wall x in [-6, 6], y = 0.5, z in [0, 3]
// standing between the camera on the -y side and the two on the +y side (triangles 2 and 3).
Mesh Ground(bool wall) {
  Mesh mesh;
  mesh.vertices.resize(wall ? 8 : 4, 3);
  mesh.vertices.topRows(4) << -2, -2, 0, 2, -2, 0, 2, 2, 0, -2, 2, 0;
  mesh.triangles.resize(wall ? 4 : 2, 3);
  mesh.triangles.topRows(2) << 0, 1, 2, 0, 2, 3;
  if (wall) {
    mesh.vertices.bottomRows(4) << -6, 0.5, 0, 6, 0.5, 0, 6, 0.5, 3, -6, 0.5, 3;
    mesh.triangles.bottomRows(2) << 4, 5, 6, 4, 6, 7;
  }
  return mesh;
}

// The scene's truth on the ground: shadow where world x < 0. Albedo varies with the world position
// (so the photos are consistent across views) between 0.35 and 0.65.
float TrueVisibility(const Eigen::Vector3d& X) { return X.x() < 0.0 ? 0.0f : 1.0f; }
Eigen::Vector3d Albedo(const Eigen::Vector3d& X) {
  const double t = 0.5 + 0.15 * std::sin(3.0 * X.x() + 2.0 * X.y());
  return {t, 0.9 * t, 0.8 * t};
}
constexpr double kSun[3] = {2.0, 1.8, 1.5}, kEnv[3] = {0.3, 0.35, 0.45};

// One rendered view: the photo of the ground under the truth, its proxy maps and true labels.
struct TestView {
  Camera camera;
  ViewMaps maps;
  Image rgb, labels, truth;
  Mask valid;
  TestView(const Camera& cam, const RayTracer& tracer, const Mesh& mesh) : camera(cam) {
    maps = RenderViewMaps(tracer, camera);
    const int w = camera.width(), h = camera.height();
    rgb.Resize(w, h, 3, 0.0f);
    labels.Resize(w, h, 1, 0.5f);
    truth.Resize(w, h, 1, 0.5f);
    valid.Resize(w, h, 1, 1);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const int tri = maps.triangle_id.at(x, y);
        if (tri < 0) continue;
        Eigen::Vector3d X = Eigen::Vector3d::Zero();
        for (int k = 0; k < 3; ++k)
          X += maps.barycentric.at(x, y, k) * mesh.vertices.row(mesh.triangles(tri, k)).transpose().cast<double>();
        // the wall (tri >= 2) is lit and grey
        const float v = tri >= 2 ? 1.0f : TrueVisibility(X);
        const Eigen::Vector3d a = tri >= 2 ? Eigen::Vector3d(0.3, 0.3, 0.3) : Albedo(X);
        for (int c = 0; c < 3; ++c) rgb.at(x, y, c) = static_cast<float>(a[c] * (v * kSun[c] + kEnv[c]));
        labels.at(x, y) = truth.at(x, y) = v;
      }
  }
  MultiViewVoteView Input() const { return {&camera, &rgb, &valid, &maps, &labels}; }
};

// Sets `label` on the ground pixels of v whose proxy point lies in the world box x in [x0, x1],
// |y| < 1; returns how many.
int Relabel(TestView& v, const Mesh& mesh, double x0, double x1, float label) {
  int count = 0;
  for (int y = 0; y < v.camera.height(); ++y)
    for (int x = 0; x < v.camera.width(); ++x) {
      const int tri = v.maps.triangle_id.at(x, y);
      if (tri < 0 || tri >= 2) continue;
      Eigen::Vector3d X = Eigen::Vector3d::Zero();
      for (int k = 0; k < 3; ++k)
        X += v.maps.barycentric.at(x, y, k) * mesh.vertices.row(mesh.triangles(tri, k)).transpose().cast<double>();
      if (X.x() >= x0 && X.x() <= x1 && std::abs(X.y()) < 1.0) {
        v.labels.at(x, y) = label;
        ++count;
      }
    }
  return count;
}

int Wrong(const Image& labels, const Image& truth) {
  int wrong = 0;
  for (size_t p = 0; p < truth.pixel_count(); ++p)
    wrong += truth.values()[p] != 0.5f && (labels.values()[p] < 0.5f) != (truth.values()[p] < 0.5f);
  return wrong;
}

// Three cameras around the ground, all seeing its centre.
std::vector<Camera> ThreeCameras() {
  return {LookAt({0.3, -4.0, 4.0}, {0, 0, 0}, 80, 60, 70.0), LookAt({3.5, 2.5, 4.0}, {0, 0, 0}, 80, 60, 70.0),
          LookAt({-3.5, 2.0, 4.5}, {0, 0, 0}, 80, 60, 70.0)};
}

TEST(VoteLabelsAcrossViews, AViewLabelledWrongNearTheBoundaryIsReconciled) {
  const Mesh mesh = Ground(false);
  const RayTracer tracer(mesh);
  std::vector<TestView> views;
  for (const Camera& c : ThreeCameras()) views.emplace_back(c, tracer, mesh);
  // View 0 calls a lit strip near the boundary (world x in [0.25, 0.6], 3-7 px from it) shadow, as
  // a label a few pixels off would; views 1 and 2 are right.
  const TestView& a = views[0];
  const int mislabelled = Relabel(views[0], mesh, 0.25, 0.6, 0.0f);
  ASSERT_GT(mislabelled, 40);
  ASSERT_EQ(Wrong(a.labels, a.truth), mislabelled);
  std::vector<MultiViewVoteView> inputs;
  for (const TestView& v : views) inputs.push_back(v.Input());
  const MultiViewVoteResult out = VoteLabelsAcrossViews(mesh, inputs);
  ASSERT_EQ(out.views.size(), 3u);
  EXPECT_EQ(Wrong(out.views[0].labels, a.truth), 0) << out.message;
  EXPECT_EQ(out.views[0].to_light, mislabelled);
  EXPECT_EQ(out.views[0].to_shadow, 0);
  // The right views keep their labels: one wrong voter against a right one and themselves.
  for (int k = 1; k < 3; ++k) {
    EXPECT_EQ(Wrong(out.views[k].labels, views[k].truth), 0) << "view " << k;
    EXPECT_EQ(out.views[k].to_light + out.views[k].to_shadow, 0) << "view " << k;
    EXPECT_GT(out.views[k].voted, 1000) << "view " << k;
  }
}

TEST(VoteLabelsAcrossViews, TwoViewsThatDisagreeKeepTheirLabels) {
  const Mesh mesh = Ground(false);
  const RayTracer tracer(mesh);
  const std::vector<Camera> cams = ThreeCameras();
  TestView a(cams[0], tracer, mesh), b(cams[1], tracer, mesh);
  for (float& l : a.labels.values())
    if (l == 1.0f) l = 0.0f;  // view 0 calls everything shadow
  const MultiViewVoteResult out = VoteLabelsAcrossViews(mesh, {a.Input(), b.Input()});
  EXPECT_EQ(out.views[0].to_light + out.views[0].to_shadow, 0);
  EXPECT_EQ(out.views[1].to_light + out.views[1].to_shadow, 0);
  EXPECT_EQ(Wrong(out.views[1].labels, b.truth), 0);
}

TEST(VoteLabelsAcrossViews, PhotoInconsistentVotersAreNotUsed) {
  // View 0's strip is wrong and two right voters see it, but their photos disagree with view 0's
  // everywhere (view 0's exposure is 2x: ln 2 = 0.69 > photo_tolerance): nothing may change.
  const Mesh mesh = Ground(false);
  const RayTracer tracer(mesh);
  std::vector<TestView> views;
  for (const Camera& c : ThreeCameras()) views.emplace_back(c, tracer, mesh);
  const int mislabelled = Relabel(views[0], mesh, 0.25, 0.6, 0.0f);
  ASSERT_GT(mislabelled, 40);
  for (float& i : views[0].rgb.values()) i *= 2.0f;
  std::vector<MultiViewVoteView> inputs;
  for (const TestView& v : views) inputs.push_back(v.Input());
  const MultiViewVoteResult out = VoteLabelsAcrossViews(mesh, inputs);
  // Only a voter's sample straddling its own shadow boundary (a mix of lit and shadow radiance)
  // can match the doubled radiance, by coincidence: a handful of (pixel, voter) pairs.
  EXPECT_LT(out.views[0].consistent_voters, 10);
  EXPECT_EQ(out.views[0].to_light + out.views[0].to_shadow, 0);
  // With the tolerance above ln 2 they count again, and fix it.
  MultiViewVoteOptions loose;
  loose.photo_tolerance = 0.8;
  const MultiViewVoteResult fixed = VoteLabelsAcrossViews(mesh, inputs, loose);
  EXPECT_EQ(fixed.views[0].to_light, mislabelled);
  EXPECT_EQ(Wrong(fixed.views[0].labels, views[0].truth), 0);
}

TEST(VoteLabelsAcrossViews, OccludedAndBackFacingProjectionsDoNotVote) {
  // A 3-m wall at y = 0.5 stands between camera 0 (on the -y side) and cameras 1 and 2 (+y side):
  // the ground camera 0 sees is hidden from 1 and 2 behind the wall, and they see the wall's back
  // face where camera 0 sees its front. Views 1 and 2 label their wall pixels shadow (wrong); the
  // photo test is switched off, so only geometry stands between those labels and view 0. Were an
  // occluded projection used, view 0's lit ground would take the wall's shadow labels; were a
  // back-facing one used, view 0's wall would.
  const Mesh mesh = Ground(true);
  const RayTracer tracer(mesh);
  std::vector<TestView> views;
  for (const Camera& c : ThreeCameras()) views.emplace_back(c, tracer, mesh);
  int wall_pixels = 0;
  for (int k = 1; k < 3; ++k)
    for (size_t p = 0; p < views[k].labels.pixel_count(); ++p)
      if (views[k].maps.triangle_id.values()[p] >= 2) {
        views[k].labels.values()[p] = 0.0f;
        ++wall_pixels;
      }
  ASSERT_GT(wall_pixels, 500);
  int own_wall = 0, own_ground = 0;
  for (int t : views[0].maps.triangle_id.values()) (t >= 2 ? own_wall : own_ground) += t >= 0;
  ASSERT_GT(own_wall, 500);
  ASSERT_GT(own_ground, 500);
  MultiViewVoteOptions geometry_only;
  geometry_only.photo_tolerance = 100.0;
  std::vector<MultiViewVoteView> inputs;
  for (const TestView& v : views) inputs.push_back(v.Input());
  const MultiViewVoteResult out = VoteLabelsAcrossViews(mesh, inputs, geometry_only);
  // Only ground points within depth_slack (0.5 % of ~5 m) of the wall's foot pass, on the
  // contact line: a few pairs, against thousands without the wall (previous tests).
  EXPECT_LT(out.views[0].consistent_voters, own_ground / 100);
  EXPECT_EQ(out.views[0].to_light + out.views[0].to_shadow, 0);
  EXPECT_EQ(Wrong(out.views[0].labels, views[0].truth), 0);
  // Views 1 and 2 see the same ground beyond the wall and agree there: they vote for each other,
  // and view 0's lit wall front never reaches their wall back.
  for (int k = 1; k < 3; ++k) {
    EXPECT_GT(out.views[k].consistent_voters, 500) << "view " << k;
    EXPECT_EQ(out.views[k].to_light + out.views[k].to_shadow, 0) << "view " << k;
  }
}

TEST(VoteLabelsAcrossViews, HardCasesStayFiniteOrAreRefused) {
  const Mesh mesh = Ground(false);
  const RayTracer tracer(mesh);
  const std::vector<Camera> cams = ThreeCameras();
  TestView a(cams[0], tracer, mesh), b(cams[1], tracer, mesh), c(cams[2], tracer, mesh);
  // NaN / negative / zero radiance, unlabelled pixels, an unlabelled view (empty labels).
  a.rgb.at(40, 30, 0) = std::numeric_limits<float>::quiet_NaN();
  a.rgb.at(41, 30, 1) = -1.0f;
  for (int x = 0; x < 80; ++x) b.rgb.at(x, 20, 2) = 0.0f;
  for (int x = 0; x < 80; ++x) b.labels.at(x, 25) = 0.5f;
  c.labels = Image();
  const MultiViewVoteResult out = VoteLabelsAcrossViews(mesh, {a.Input(), b.Input(), c.Input()});
  ASSERT_EQ(out.views.size(), 3u);
  EXPECT_TRUE(out.views[2].labels.empty());
  for (int k = 0; k < 2; ++k)
    for (float l : out.views[k].labels.values()) EXPECT_TRUE(l == 0.0f || l == 0.5f || l == 1.0f);
  EXPECT_EQ(out.views[0].labels.at(40, 30), a.labels.at(40, 30));  // the NaN pixel is not voted on
  // A single view: nothing to vote with.
  const MultiViewVoteResult alone = VoteLabelsAcrossViews(mesh, {a.Input()});
  EXPECT_EQ(alone.views[0].voted, 0);
  // Mismatched sizes, a proxy without triangles and bad options are refused with an Error.
  Image small(10, 10, 1, 1.0f);
  MultiViewVoteView bad = b.Input();
  bad.labels = &small;
  EXPECT_THROW(VoteLabelsAcrossViews(mesh, {a.Input(), bad}), Error);
  Mesh empty;
  empty.vertices.resize(0, 3);
  empty.triangles.resize(0, 3);
  EXPECT_THROW(VoteLabelsAcrossViews(empty, {a.Input(), b.Input()}), Error);
  MultiViewVoteOptions nan_margin;
  nan_margin.margin = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(VoteLabelsAcrossViews(mesh, {a.Input(), b.Input()}, nan_margin), Error);
}

TEST(VoteFinalVisibilityAcrossViews, AViewWhoseVIsAcrossHalfNearTheBoundaryIsMovedAndRedivided) {
  // The views' final v: the truth, except view 0's lit strip near the boundary (world x in
  // [0.25, 0.6]) at v = 0.3, the wrong side of ½ (its label may be right: stage 6-7's v is not).
  const Mesh mesh = Ground(false);
  const RayTracer tracer(mesh);
  std::vector<TestView> views;
  for (const Camera& c : ThreeCameras()) views.emplace_back(c, tracer, mesh);
  const int wrong = Relabel(views[0], mesh, 0.25, 0.6, 0.3f);
  ASSERT_GT(wrong, 40);
  ASSERT_EQ(Wrong(views[0].labels, views[0].truth), wrong);
  std::vector<MultiViewVoteView> inputs;
  for (const TestView& v : views) inputs.push_back(v.Input());
  const MultiViewVoteResult out = VoteFinalVisibilityAcrossViews(mesh, inputs);
  ASSERT_EQ(out.views.size(), 3u);
  EXPECT_EQ(out.views[0].to_light, wrong) << out.message;
  EXPECT_EQ(out.views[0].to_shadow, 0);
  EXPECT_EQ(Wrong(out.views[0].labels, views[0].truth), 0);
  for (int k = 1; k < 3; ++k) EXPECT_EQ(out.views[k].to_light + out.views[k].to_shadow, 0) << "view " << k;
  // A moved pixel takes the mean of its v and its voters' (1 where both see it lit): in (0.5, 1).
  int moved_mean = 0;
  for (size_t p = 0; p < views[0].labels.pixel_count(); ++p)
    if (views[0].labels.values()[p] == 0.3f) {
      const float v = out.views[0].labels.values()[p];
      EXPECT_GT(v, 0.5f);
      EXPECT_LE(v, 1.0f);
      moved_mean += std::abs(v - (0.3f + 2.0f) / 3.0f) < 1e-4f;
    }
  EXPECT_GT(moved_mean, wrong / 2);

  // The layers take the voted v, its label and R = I / (v·S_sun + S_env) re-divided, finite.
  const TestView& a = views[0];
  IntrinsicLayers layers;
  layers.visibility = a.labels;
  layers.shadow_label = a.truth;
  layers.reflectance.Resize(80, 60, 3, 0.5f);
  layers.sun_shading.Resize(80, 60, 3, 0.0f);
  layers.sky_shading.Resize(80, 60, 3, 0.0f);
  layers.indirect_shading.Resize(80, 60, 3, 0.0f);
  for (size_t p = 0; p < a.rgb.pixel_count(); ++p)
    for (int c = 0; c < 3; ++c) {
      layers.sun_shading.values()[p * 3 + c] = static_cast<float>(kSun[c]);
      layers.sky_shading.values()[p * 3 + c] = static_cast<float>(kEnv[c]);
    }
  EXPECT_EQ(ApplyVotedVisibility(a.rgb, out.views[0].labels, &layers), wrong);
  for (size_t p = 0; p < a.rgb.pixel_count(); ++p) {
    const float v = layers.visibility.values()[p];
    EXPECT_EQ(v, out.views[0].labels.values()[p]);
    if (a.labels.values()[p] != 0.3f) continue;
    EXPECT_EQ(layers.shadow_label.values()[p], 1.0f);
    for (int c = 0; c < 3; ++c) {
      const float r = layers.reflectance.values()[p * 3 + c];
      ASSERT_TRUE(std::isfinite(r));
      EXPECT_NEAR(r, a.rgb.values()[p * 3 + c] / (v * kSun[c] + kEnv[c]), 1e-5);
    }
  }

  // Photo-inconsistent voters (view 0 exposed 2x: ln 2 > photo_tolerance) are not used.
  for (float& i : views[0].rgb.values()) i *= 2.0f;
  const MultiViewVoteResult inconsistent = VoteFinalVisibilityAcrossViews(mesh, inputs);
  EXPECT_LT(inconsistent.views[0].consistent_voters, 10);
  EXPECT_EQ(inconsistent.views[0].to_light + inconsistent.views[0].to_shadow, 0);
  // NaN v neither votes nor is voted on; every output finite.
  views[1].labels.at(40, 30) = std::numeric_limits<float>::quiet_NaN();
  const MultiViewVoteResult with_nan = VoteFinalVisibilityAcrossViews(mesh, inputs);
  EXPECT_TRUE(std::isnan(with_nan.views[1].labels.at(40, 30)));
  for (int k : {0, 2})
    for (float v : with_nan.views[k].labels.values()) EXPECT_TRUE(v >= 0.0f && v <= 1.0f);
}

TEST(VoteFinalVisibilityAcrossViews, JustAcrossMovesToHalfPlusOrMinusAHundredth) {
  const Mesh mesh = Ground(false);
  const RayTracer tracer(mesh);
  std::vector<TestView> views;
  for (const Camera& c : ThreeCameras()) views.emplace_back(c, tracer, mesh);
  const int wrong = Relabel(views[0], mesh, 0.25, 0.6, 0.3f);
  ASSERT_GT(wrong, 40);
  std::vector<MultiViewVoteView> inputs;
  for (const TestView& v : views) inputs.push_back(v.Input());
  MultiViewVoteOptions options;
  options.move_to_mean = false;
  const MultiViewVoteResult out = VoteFinalVisibilityAcrossViews(mesh, inputs, options);
  EXPECT_EQ(out.views[0].to_light, wrong);
  for (size_t p = 0; p < views[0].labels.pixel_count(); ++p) {
    if (views[0].labels.values()[p] == 0.3f) {
      EXPECT_EQ(out.views[0].labels.values()[p], 0.51f);
    }
  }
}

TEST(OtherViewsShadowEvidence, IsTheOtherViewsMeanShadowFractionLeaveOneOut) {
  // View 0's strip (world x in [0.25, 0.6], lit) at v = 0.3; views 1 and 2 right. View 0's evidence
  // there is the others' 1 − v = 0 (its own v does not count); views 1 and 2 see the strip as
  // (1 − 0.3 + 1 − 1) / 2 = 0.35 shadow; every value is −1 or in [0, 1].
  const Mesh mesh = Ground(false);
  const RayTracer tracer(mesh);
  std::vector<TestView> views;
  for (const Camera& c : ThreeCameras()) views.emplace_back(c, tracer, mesh);
  const Image truth0 = views[0].labels;
  ASSERT_GT(Relabel(views[0], mesh, 0.25, 0.6, 0.3f), 40);
  std::vector<MultiViewVoteView> inputs;
  for (const TestView& v : views) inputs.push_back(v.Input());
  const std::vector<Image> evidence = OtherViewsShadowEvidence(mesh, inputs);
  ASSERT_EQ(evidence.size(), 3u);
  int strip = 0, agreeing = 0, with_evidence = 0;
  for (size_t p = 0; p < views[0].labels.pixel_count(); ++p) {
    const float e = evidence[0].values()[p];
    EXPECT_TRUE(e == -1.0f || (e >= 0.0f && e <= 1.0f));
    if (e < 0.0f) continue;
    ++with_evidence;
    if (views[0].labels.values()[p] == 0.3f) {
      ++strip;
      EXPECT_NEAR(e, 0.0f, 1e-6f);
    } else if (truth0.values()[p] == 0.0f || truth0.values()[p] == 1.0f) {
      // away from the boundary the others agree with the truth
      agreeing += std::abs(e - (1.0f - truth0.values()[p])) < 1e-6f;
    }
  }
  EXPECT_GT(strip, 40);
  EXPECT_GT(agreeing, with_evidence / 2);
  int half_way = 0;
  for (int k = 1; k < 3; ++k)
    for (const float e : evidence[k].values()) half_way += std::abs(e - 0.35f) < 1e-4f;
  EXPECT_GT(half_way, 40);
  // A view without labels gets no evidence and gives none.
  const Image none;
  inputs[2].labels = &none;
  const std::vector<Image> two = OtherViewsShadowEvidence(mesh, inputs);
  EXPECT_TRUE(two[2].empty());
  int only_view0 = 0;  // view 1's evidence on the strip is now view 0's alone: 1 − 0.3
  for (const float e : two[1].values()) only_view0 += std::abs(e - 0.7f) < 1e-4f;
  EXPECT_GT(only_view0, 40);
}

}  // namespace
}  // namespace sunshift
