#include "geometry/proxy_refine.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"
#include "testing/sphere_photos.h"

namespace sunshift {
namespace {

using testing::Photos;
using testing::Sphere;

// Mean and largest |distance from the origin − radius| over the vertices of the band |z| < 0.6 ·
// radius, which the ring of cameras sees from several sides (the caps are seen by fewer than two
// views at a useful angle and are anchored).
double MeanRadiusError(const Mesh& mesh, double radius, double* worst = nullptr) {
  double sum = 0, max = 0;
  int count = 0;
  for (Eigen::Index v = 0; v < mesh.vertices.rows(); ++v) {
    const Eigen::Vector3d p = mesh.vertices.row(v).cast<double>().transpose();
    if (std::abs(p.z()) >= 0.6 * radius) continue;
    const double e = std::abs(p.norm() - 1.0);
    sum += e;
    max = std::max(max, e);
    ++count;
  }
  if (worst) *worst = max;
  return count > 0 ? sum / count : 1e9;
}

TEST(ProxyRefine, MovesAFattenedSphereOntoTheSurfaceThePhotosSee) {
  const std::vector<View> views = Photos(Sphere(1.0), 8);
  const Mesh fat = Sphere(1.08);  // 8 cm of inflation, as a voxel remesh + inflation leaves it
  ProxyRefineOptions options;
  options.enabled = true;
  options.max_offset_m = 0.15;
  const ProxyRefineResult r = RefineProxy(fat, views, options);
  ASSERT_EQ(r.rounds.size(), 3u);
  EXPECT_GT(r.rounds[0].searched_vertices, fat.vertex_count() / 3);
  // The photo cost falls round by round, and the solve converged each time.
  EXPECT_LT(r.rounds.back().mean_cost_at_zero, 0.5 * r.rounds[0].mean_cost_at_zero);
  for (const ProxyRefineRound& round : r.rounds) {
    EXPECT_TRUE(round.cg_converged);
    EXPECT_LE(round.cg_residual, options.cg_tolerance * 10);
  }
  // The searched vertices (seen by two views) went in by the 8 cm of inflation in the first round;
  // their neighbours seen by fewer stay anchored, so the band's mean error falls by more than half.
  double went_in = 0;
  for (const ProxyRefineRound& round : r.rounds) went_in += round.mean_signed_offset_m;
  EXPECT_LT(r.rounds[0].mean_signed_offset_m, -0.04);
  EXPECT_NEAR(went_in, -0.08, 0.015);
  EXPECT_NEAR(MeanRadiusError(fat, 1.08), 0.08, 1e-3);
  EXPECT_LT(MeanRadiusError(r.mesh, 1.08), 0.035);
  double moved_error = 0;
  int moved = 0;
  for (Eigen::Index v = 0; v < r.mesh.vertices.rows(); ++v)
    if (r.offset_m[v] < -0.05) {
      moved_error += std::abs(r.mesh.vertices.row(v).cast<double>().norm() - 1.0);
      ++moved;
    }
  ASSERT_GT(moved, 100);
  EXPECT_LT(moved_error / moved, 0.01);  // and those that moved landed on the surface
  EXPECT_EQ(r.mesh.triangles, fat.triangles);  // only vertices move
  for (const float d : r.offset_m) EXPECT_LE(std::abs(d), options.max_offset_m + 1e-6);
}

TEST(ProxyRefine, LeavesTheExactSurfaceWhereItIs) {
  // Level 0 of the courtyard is exact geometry: refinement must not damage it.
  const Mesh truth = Sphere(1.0);
  const std::vector<View> views = Photos(truth, 8);
  ProxyRefineOptions options;
  options.enabled = true;
  options.max_offset_m = 0.15;
  const ProxyRefineResult r = RefineProxy(truth, views, options);
  double worst = 0;
  EXPECT_LT(MeanRadiusError(r.mesh, 1.0, &worst), 0.005);
  EXPECT_LT(worst, 0.05);
}

TEST(ProxyRefine, BadInputIsAClearErrorOrLeftAlone) {
  const Mesh truth = Sphere(1.0, 8, 16);
  EXPECT_THROW(RefineProxy(truth, {}, {}), Error);  // no views
  std::vector<View> unloaded = {View{"v", "", testing::LookAtOrigin({4, 0, 0}, 32, 24, 30.0), {}}};
  EXPECT_THROW(RefineProxy(truth, unloaded, {}), Error);  // photos not loaded
  ProxyRefineOptions bad;
  bad.step_m = 0;
  EXPECT_THROW(RefineProxy(truth, Photos(truth, 2), bad), Error);
  bad = {};
  bad.min_views = 1;
  EXPECT_THROW(RefineProxy(truth, Photos(truth, 2), bad), Error);

  // One view: nothing is seen by two, so nothing moves (and the solve has nothing to do).
  const ProxyRefineResult one = RefineProxy(truth, Photos(truth, 1), {});
  EXPECT_EQ(one.moved_vertices, 0u);
  EXPECT_EQ(one.mesh.vertices, truth.vertices);

  // A vertex without a normal (unreferenced, and one only in a zero-area triangle) stays put and
  // every output is finite.
  Mesh odd = truth;
  const Eigen::Index n = odd.vertices.rows();
  odd.vertices.conservativeResize(n + 2, 3);
  odd.vertices.row(n) << 0.0f, 0.0f, 0.5f;       // inside, unreferenced
  odd.vertices.row(n + 1) << 1.0f, 0.0f, 0.0f;   // on a degenerate triangle (repeated vertex)
  odd.triangles.conservativeResize(odd.triangles.rows() + 1, 3);
  odd.triangles.bottomRows(1) << static_cast<int>(n + 1), static_cast<int>(n + 1), 0;
  const ProxyRefineResult r = RefineProxy(odd, Photos(truth, 6), {});
  EXPECT_TRUE(r.mesh.vertices.allFinite());
  EXPECT_EQ(r.mesh.vertices.row(n), odd.vertices.row(n));
  for (const float d : r.offset_m) EXPECT_TRUE(std::isfinite(d));
}

}  // namespace
}  // namespace sunshift
