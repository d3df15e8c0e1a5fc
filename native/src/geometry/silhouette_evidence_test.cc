#include "geometry/silhouette_evidence.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"
#include "testing/look_at.h"
#include "testing/sphere_photos.h"
#include "testing/temp_dir.h"

namespace sunshift {
namespace {

using testing::Join;

constexpr int kW = 96, kH = 72;

// A 6 x 6 m wall in the plane y = 1, facing -y (the cameras).
Mesh Wall() {
  Mesh m;
  m.vertices.resize(4, 3);
  m.vertices << -3, 1, -3, 3, 1, -3, 3, 1, 3, -3, 1, 3;
  m.triangles.resize(2, 3);
  m.triangles << 0, 1, 2, 0, 2, 3;
  return m;
}

Mesh Ball(double radius) { return testing::Sphere(radius, 24, 48); }

// Photos of `truth` (a Lambertian scene under one lighting: a point has one colour in every view):
// a red-brown textured wall, a green textured ball, a blue direction-dependent sky; `uniform` paints
// everything one grey.
std::vector<View> Photos(const Mesh& truth, int count, bool uniform = false) {
  const RayTracer tracer(truth, "truth");
  std::vector<View> views;
  for (int k = 0; k < count; ++k) {
    const double a = -0.45 + 0.9 * k / std::max(1, count - 1);
    const Eigen::Vector3d eye(4.0 * std::sin(a), -4.0 * std::cos(a), k % 2 ? 0.6 : -0.3);
    View view{"view_" + std::to_string(k), "", testing::LookAt(eye, Eigen::Vector3d::Zero(), kW, kH, 90.0), {}};
    const ViewMaps maps = RenderViewMaps(tracer, view.camera);
    view.image.rgb.Resize(kW, kH, 3);
    view.image.valid.Resize(kW, kH, 1, 1);
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        const int tri = maps.triangle_id.at(x, y);
        Eigen::Vector3d colour;
        if (uniform) {
          colour = Eigen::Vector3d(0.4, 0.4, 0.4);
        } else if (tri >= 0) {
          Eigen::Vector3d p = Eigen::Vector3d::Zero();
          for (int c = 0; c < 3; ++c)
            p += maps.barycentric.at(x, y, c) * truth.vertices.row(truth.triangles(tri, c)).cast<double>().transpose();
          if (p.y() > 0.99) {  // the wall
            const double t = 0.5 + 0.35 * std::sin(9 * p.x()) * std::sin(9 * p.z() + 1.0);
            colour = t * Eigen::Vector3d(0.8, 0.45, 0.3);
          } else {  // the ball
            const double t = 0.6 + 0.3 * std::sin(20 * p.x()) * std::cos(20 * p.z());
            colour = t * Eigen::Vector3d(0.15, 0.5, 0.12);
          }
        } else {
          const Eigen::Vector3d d = *view.camera.WorldRayFromImage({x + 0.5, y + 0.5});
          colour = Eigen::Vector3d(0.2, 0.3, 0.6) * (1.0 + 0.5 * std::sin(30 * d.x() + 20 * d.z()));
        }
        for (int c = 0; c < 3; ++c) view.image.rgb.at(x, y, c) = static_cast<float>(colour[c]);
      }
    views.push_back(std::move(view));
  }
  return views;
}

// Is the segment really empty: the truth's first hit along it lies at or beyond its end?
bool TrulyFree(const RayTracer& truth, const FreeSegment& s) {
  RayBatch batch;
  batch.origins.resize(1, 3);
  batch.directions.resize(1, 3);
  const Eigen::Vector3d d = (s.to - s.from).normalized();
  batch.origins.row(0) = s.from.cast<float>().transpose();
  batch.directions.row(0) = d.cast<float>().transpose();
  const HitBatch hit = truth.Intersect(batch);
  return hit.triangle[0] < 0 || hit.t[0] >= (s.to - s.from).norm() - 1e-4;
}

// Distance from the line through the segment to the ball's centre (the origin).
double LineDistanceToOrigin(const FreeSegment& s) {
  const Eigen::Vector3d d = (s.to - s.from).normalized();
  return (s.from - s.from.dot(d) * d).norm();
}

TEST(SilhouetteEvidence, SeesThroughTheRimOfATooBigBallAndNotThroughTheBall) {
  const Mesh truth = Join(Wall(), Ball(0.3));
  const std::vector<View> views = Photos(truth, 4);
  const RayTracer proxy(Join(Wall(), Ball(0.5)));  // the ball fattened by 20 cm
  const RayTracer truth_tracer(truth);
  SilhouetteReport report;
  const FreeSegments segments = SilhouetteFreeSegments(views, proxy, {}, &report);
  EXPECT_GT(report.candidates, 500u) << report.Summary();
  ASSERT_GT(segments.size(), 150u) << report.Summary();
  size_t free = 0;
  for (const FreeSegment& s : segments) {
    ASSERT_TRUE(s.from.allFinite() && s.to.allFinite());
    EXPECT_GT(s.weight, 0.0f);
    EXPECT_LE(s.weight, 1.0f);
    EXPECT_GE(s.view, 0);
    free += TrulyFree(truth_tracer, s);
    // The segment passes the fattened rim, never through the true ball (radius 0.3).
    EXPECT_GT(LineDistanceToOrigin(s), 0.28);
    EXPECT_LT(LineDistanceToOrigin(s), 0.52);
    // It ends short of the wall (y = 1), beyond the ball.
    EXPECT_LT(s.to.y(), 1.0);
    EXPECT_GT(s.to.y(), 0.5);
  }
  EXPECT_GE(free, segments.size() * 97 / 100) << free << " of " << segments.size();
  EXPECT_EQ(report.emitted, segments.size());
  size_t per_view = 0;
  for (const size_t n : report.emitted_per_view) per_view += n;
  EXPECT_EQ(per_view, segments.size());
}

TEST(SilhouetteEvidence, AnExactProxyGivesNoSegmentThroughTheBall) {
  const Mesh truth = Join(Wall(), Ball(0.3));
  const std::vector<View> views = Photos(truth, 4);
  const RayTracer proxy(truth);
  SilhouetteReport report;
  const FreeSegments segments = SilhouetteFreeSegments(views, proxy, {}, &report);
  EXPECT_GT(report.candidates, 200u) << report.Summary();
  // Only the ball's silhouette pixels (mixed colours at 1-pixel precision) could fool the test.
  EXPECT_LT(segments.size(), report.candidates / 50) << report.Summary();
}

TEST(SilhouetteEvidence, AUniformColourSceneGivesNoEvidence) {
  const Mesh truth = Join(Wall(), Ball(0.3));
  const std::vector<View> views = Photos(truth, 4, /*uniform=*/true);
  const RayTracer proxy(Join(Wall(), Ball(0.5)));
  SilhouetteReport report;
  const FreeSegments segments = SilhouetteFreeSegments(views, proxy, {}, &report);
  EXPECT_GT(report.candidates, 500u);
  EXPECT_GT(report.ambiguous, 500u);  // b matches, and so does e
  EXPECT_TRUE(segments.empty()) << report.Summary();
  EXPECT_EQ(report.weight_sum, 0.0);
}

TEST(SilhouetteEvidence, NothingBehindTheBlobIsTestedAgainstTheSkyOrGivesNothing) {
  const Mesh truth = Ball(0.3);
  const std::vector<View> views = Photos(truth, 4);
  const RayTracer proxy(Ball(0.5));
  const RayTracer truth_tracer(truth);
  // Off: such rays are counted and give nothing.
  SilhouetteEvidenceOptions off;
  off.sky_behind = false;
  SilhouetteReport report;
  FreeSegments segments = SilhouetteFreeSegments(views, proxy, off, &report);
  EXPECT_TRUE(segments.empty());
  EXPECT_EQ(report.candidates, 0u);
  EXPECT_GT(report.sky_behind, 500u) << report.Summary();
  EXPECT_GT(report.misses, 0u);
  // On (the default): the sky in the ray's direction, as the other views photograph it, is b.
  segments = SilhouetteFreeSegments(views, proxy, {}, &report);
  EXPECT_GT(report.sky_candidates, 500u);
  EXPECT_EQ(report.sky_candidates, report.candidates);
  ASSERT_GT(segments.size(), 50u) << report.Summary();
  EXPECT_EQ(report.sky_emitted, segments.size());
  size_t free = 0;
  for (const FreeSegment& s : segments) {
    free += TrulyFree(truth_tracer, s);
    EXPECT_GT(LineDistanceToOrigin(s), 0.28);
    EXPECT_LT(LineDistanceToOrigin(s), 0.52);
    EXPECT_GT(s.weight, 0.0f);
  }
  EXPECT_GE(free, segments.size() * 97 / 100) << free << " of " << segments.size();
}

TEST(SilhouetteEvidence, ASingleViewHasNoWitnessAndGivesNothing) {
  const Mesh truth = Join(Wall(), Ball(0.3));
  std::vector<View> views = Photos(truth, 4);
  views.erase(views.begin() + 1, views.end());
  const RayTracer proxy(Join(Wall(), Ball(0.5)));
  SilhouetteReport report;
  const FreeSegments segments = SilhouetteFreeSegments(views, proxy, {}, &report);
  EXPECT_TRUE(segments.empty());
  EXPECT_GT(report.candidates, 100u);
  EXPECT_EQ(report.few_views, report.candidates);
}

TEST(SilhouetteEvidence, NonFinitePixelsAreSkippedNeverEmitted) {
  const Mesh truth = Join(Wall(), Ball(0.3));
  std::vector<View> views = Photos(truth, 5);
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  // View 0 entirely non-finite (NaN and inf, still marked valid); a block of view 1 masked invalid.
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) views[0].image.rgb.at(x, y, (x + y) % 3) = (x % 2) ? nan : inf;
  for (int y = 0; y < 15; ++y)
    for (int x = 0; x < 20; ++x) views[1].image.valid.at(x, y) = 0;
  const RayTracer proxy(Join(Wall(), Ball(0.5)));
  const RayTracer truth_tracer(truth);
  SilhouetteReport report;
  const FreeSegments segments = SilhouetteFreeSegments(views, proxy, {}, &report);
  EXPECT_EQ(report.invalid_pixels, static_cast<size_t>(kW * kH + 20 * 15));
  EXPECT_EQ(report.emitted_per_view[0], 0u);
  EXPECT_GT(segments.size(), 50u) << report.Summary();  // views 1-4 still see through
  for (const FreeSegment& s : segments) {
    EXPECT_TRUE(s.from.allFinite() && s.to.allFinite() && std::isfinite(s.weight));
    EXPECT_NE(s.view, 0);
  }
  // The input is not modified.
  EXPECT_TRUE(std::isnan(views[0].image.rgb.at(1, 0, 1)));
  EXPECT_EQ(views[1].image.valid.at(5, 5), 0);
}

TEST(SilhouetteEvidence, DegenerateTrianglesAndGrazingRaysDoNotBreakTheWalk) {
  const Mesh truth = Join(Wall(), Ball(0.3));
  const std::vector<View> views = Photos(truth, 4);
  Mesh proxy_mesh = Join(Wall(), Ball(0.5));
  // A zero-area triangle in front of the ball, and a wall seen exactly edge-on (plane x = 0 through
  // the cameras' axis would be edge-on only for one; this one, z = -0.55, is grazing for all).
  Mesh extra;
  extra.vertices.resize(6, 3);
  extra.vertices << 0, -1, 0, 0, -1, 0, 0, -1, 0.001f, -3, -1, -0.55f, 3, -1, -0.55f, 3, 1, -0.55f;
  extra.triangles.resize(2, 3);
  extra.triangles << 0, 1, 2, 3, 4, 5;
  const RayTracer proxy(Join(proxy_mesh, extra));
  SilhouetteReport report;
  const FreeSegments segments = SilhouetteFreeSegments(views, proxy, {}, &report);
  EXPECT_GT(segments.size(), 100u) << report.Summary();
  for (const FreeSegment& s : segments) EXPECT_TRUE(s.from.allFinite() && s.to.allFinite());
}

TEST(SilhouetteEvidence, RejectsUnloadedPhotosAndBadOptionsByName) {
  const Mesh truth = Join(Wall(), Ball(0.3));
  std::vector<View> views = Photos(truth, 2);
  const RayTracer proxy(truth);
  SilhouetteEvidenceOptions bad;
  bad.mismatch_min = bad.match_tolerance;  // must exceed it
  EXPECT_THROW(SilhouetteFreeSegments(views, proxy, bad), Error);
  bad = {};
  bad.match_tolerance = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(SilhouetteFreeSegments(views, proxy, bad), Error);
  EXPECT_THROW(SilhouetteFreeSegments({}, proxy), Error);
  views[1].image.rgb = Image();
  try {
    SilhouetteFreeSegments(views, proxy);
    FAIL() << "expected Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("view_1"), std::string::npos) << e.what();
  }
}

TEST(SilhouetteEvidence, ColourDistanceIsBrightnessNormalisedAndNeverNaN) {
  const double eps = 1e-3;
  EXPECT_NEAR(SilhouetteColourDistance({0.2, 0.2, 0.2}, {0.2, 0.2, 0.2}, eps), 0.0, 1e-12);
  // A 20 % change reads the same on a dark and a bright surface.
  const double dark = SilhouetteColourDistance({0.05, 0.05, 0.05}, {0.06, 0.06, 0.06}, eps);
  const double bright = SilhouetteColourDistance({0.5, 0.5, 0.5}, {0.6, 0.6, 0.6}, eps);
  EXPECT_NEAR(dark, bright, 0.02);
  EXPECT_GT(SilhouetteColourDistance({0.1, 0.4, 0.1}, {0.4, 0.2, 0.1}, eps), 0.6);
  EXPECT_TRUE(std::isinf(SilhouetteColourDistance({NAN, 0, 0}, {0, 0, 0}, eps)));
  EXPECT_TRUE(std::isfinite(SilhouetteColourDistance({-1, 0, 0}, {0, 0, 0}, eps)));  // negative clamps to 0
}

TEST(SilhouetteEvidence, SegmentsRoundTripThroughPlyAndBadFilesAreNamed) {
  testing::TempDir dir;
  FreeSegments segments(3);
  for (int k = 0; k < 3; ++k) {
    segments[k].from = Eigen::Vector3d(k, 0.5, -1);
    segments[k].to = Eigen::Vector3d(k + 0.25, 2, 3.5);
    segments[k].weight = 0.25f * k;
    segments[k].view = 7 - k;
  }
  const std::string path = dir.File("segments.ply");
  WriteFreeSegmentsPly(path, segments);
  const FreeSegments back = ReadFreeSegmentsPly(path);
  ASSERT_EQ(back.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_TRUE(back[k].from.isApprox(segments[k].from, 1e-6));
    EXPECT_TRUE(back[k].to.isApprox(segments[k].to, 1e-6));
    EXPECT_EQ(back[k].weight, segments[k].weight);
    EXPECT_EQ(back[k].view, segments[k].view);
  }
  EXPECT_TRUE(ReadFreeSegmentsPly([&] {
                const std::string p = dir.File("empty.ply");
                WriteFreeSegmentsPly(p, {});
                return p;
              }()).empty());
  const std::string bad = dir.Write("bad.ply", "ply\nformat ascii 1.0\nelement vertex 2\nend_header\n");
  try {
    ReadFreeSegmentsPly(bad);
    FAIL() << "expected Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.ply"), std::string::npos);
  }
  // Truncated: the header announces 3 segments, the body holds one vertex.
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string cut = dir.Write("cut.ply", bytes.substr(0, bytes.find("end_header\n") + 11 + 12));
  EXPECT_THROW(ReadFreeSegmentsPly(cut), Error);
  FreeSegments nan_segment(1);
  nan_segment[0].to.x() = NAN;
  EXPECT_THROW(WriteFreeSegmentsPly(dir.File("nan.ply"), nan_segment), Error);
}

}  // namespace
}  // namespace sunshift
