#include "geometry/raytracer.h"

#include <gtest/gtest.h>

#include <cmath>

#include "geometry/view_maps.h"

namespace sunshift {
namespace {

// A square [-s, s]^2 in the plane z = height, normal +z.
Mesh Square(float s, float height) {
  Mesh mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices << -s, -s, height, s, -s, height, s, s, height, -s, s, height;
  mesh.triangles.resize(2, 3);
  mesh.triangles << 0, 1, 2, 0, 2, 3;
  return mesh;
}

TEST(RayTracer, HitsAndMisses) {
  const RayTracer tracer(Square(1.0f, 0.0f));
  RayBatch rays;
  rays.origins.resize(3, 3);
  rays.directions.resize(3, 3);
  rays.origins << 0.25f, 0.5f, 3.0f,  0.25f, 0.5f, 3.0f,  5.0f, 5.0f, 3.0f;
  rays.directions << 0, 0, -1,  0, 0, 1,  0, 0, -1;
  const HitBatch hits = tracer.Intersect(rays);
  EXPECT_NEAR(hits.t[0], 3.0f, 1e-5);
  EXPECT_GE(hits.triangle[0], 0);
  EXPECT_EQ(hits.triangle[1], -1);  // pointing away
  EXPECT_TRUE(std::isinf(hits.t[1]));
  EXPECT_EQ(hits.triangle[2], -1);  // outside the square
  // The barycentric weights reproduce the hit point.
  const int tri = hits.triangle[0];
  Eigen::Vector3f p = Eigen::Vector3f::Zero();
  for (int k = 0; k < 3; ++k) p += hits.barycentric(0, k) * tracer.mesh().vertices.row(tracer.mesh().triangles(tri, k)).transpose();
  EXPECT_LT((p - Eigen::Vector3f(0.25f, 0.5f, 0.0f)).norm(), 1e-5);
  EXPECT_NEAR(tracer.triangle_normals()(tri, 2), 1.0f, 1e-6);

  const std::vector<uint8_t> occluded = tracer.Occluded(rays);
  EXPECT_EQ(occluded, (std::vector<uint8_t>{1, 0, 0}));
  rays.t_far = 2.0f;  // stops short of the plane
  EXPECT_EQ(tracer.Occluded(rays)[0], 0);
}

TEST(RayTracer, LargeBatchMatchesAnalyticPlane) {
  const RayTracer tracer(Square(100.0f, 1.0f));
  const int n = 100000;  // many streams, several threads
  RayBatch rays;
  rays.origins = Points3f::Zero(n, 3);
  rays.directions.resize(n, 3);
  for (int i = 0; i < n; ++i) {
    const float a = 0.001f * i;
    rays.directions.row(i) << 0.5f * std::cos(a), 0.5f * std::sin(a), 1.0f;
  }
  const HitBatch hits = tracer.Intersect(rays);
  for (int i = 0; i < n; ++i) ASSERT_NEAR(hits.t[i], 1.0f, 1e-5) << i;  // t in direction units
}

TEST(ViewMaps, DepthOfAKnownPlaneIsAnalytic) {
  // Camera at the origin looking down +z (identity pose) at the plane z = 4, tilted camera-free.
  const RayTracer tracer(Square(50.0f, 4.0f));
  const Camera camera(CameraModel::kOpenCV, 64, 48, {40, 42, 31.5, 24.5, -0.05, 0.01, 0.001, 0.0005});
  const ViewMaps maps = RenderViewMaps(tracer, camera);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) {
      ASSERT_GE(maps.triangle_id.at(x, y), 0);
      EXPECT_NEAR(maps.depth_m.at(x, y), 4.0f, 2e-5);  // depth along the optical axis
      EXPECT_NEAR(maps.normal_world.at(x, y, 2), 1.0f, 1e-6);
    }
  // A tilted plane z = 4 + 0.5 x (through the same mesh rotated) has depth 4 / (1 - 0.5 X/Z).
  Mesh tilted = Square(50.0f, 0.0f);
  for (int i = 0; i < 4; ++i) tilted.vertices(i, 2) = 4.0f + 0.5f * tilted.vertices(i, 0);
  const RayTracer tilted_tracer(tilted);
  const Camera pinhole(CameraModel::kPinhole, 32, 32, {30, 30, 16, 16});
  const ViewMaps tilted_maps = RenderViewMaps(tilted_tracer, pinhole);
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x) {
      const double xn = (x + 0.5 - 16) / 30.0;  // X / Z of the pixel's ray
      EXPECT_NEAR(tilted_maps.depth_m.at(x, y), 4.0 / (1.0 - 0.5 * xn), 1e-4);
    }
}

TEST(ViewMaps, MissesAreMarked) {
  const RayTracer tracer(Square(1.0f, 4.0f));
  const Camera camera(CameraModel::kSimplePinhole, 40, 40, {10, 20, 20});  // wide: sees past the square
  const ViewMaps maps = RenderViewMaps(tracer, camera);
  EXPECT_EQ(maps.triangle_id.at(0, 0), -1);
  EXPECT_EQ(maps.depth_m.at(0, 0), 0.0f);
  EXPECT_GE(maps.triangle_id.at(20, 20), 0);
}

TEST(ViewMaps, ProgressCanCancel) {
  const RayTracer tracer(Square(1.0f, 4.0f));
  const Camera camera(CameraModel::kSimplePinhole, 40, 40, {10, 20, 20});
  const Progress stop([](const std::string&, double) { return false; });
  EXPECT_THROW(RenderViewMaps(tracer, camera, stop), Cancelled);
}

}  // namespace
}  // namespace sunshift
