#include "intrinsic/layers.h"

#include <gtest/gtest.h>

#include <cmath>

namespace sunshift {
namespace {

// A square far below the pixels: it occludes nothing, so only the cosine decides.
Mesh FarSquare() {
  Mesh mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices << -1, -1, -100, 1, -1, -100, 1, 1, -100, -1, 1, -100;
  mesh.triangles.resize(2, 3);
  mesh.triangles << 0, 1, 2, 0, 2, 3;
  return mesh;
}

TEST(ProxySunVisibility, AGrazingSunIsAttachedShadow) {
  // One pixel per n·ω: facing away, the round-off of an edge-on wall (both signs), below and
  // above kGrazingSunCosine, and plainly sun-facing.
  const float cosines[] = {-0.5f, -1e-7f, 0.0f, 4e-7f, 5e-4f, 2e-3f, 0.5f};
  const int n = static_cast<int>(std::size(cosines));
  const Eigen::Vector3d sun(0.0, 0.0, 1.0);
  PixelLighting lighting;
  lighting.covered.Resize(n, 1, 1, 1);
  lighting.normal_world.Resize(n, 1, 3, 0.0f);
  lighting.position_world.Resize(n, 1, 3, 0.0f);
  for (int x = 0; x < n; ++x) {
    // Unit normal with n·ω = cosines[x].
    lighting.normal_world.at(x, 0, 0) = std::sqrt(1.0f - cosines[x] * cosines[x]);
    lighting.normal_world.at(x, 0, 2) = cosines[x];
    lighting.position_world.at(x, 0, 0) = static_cast<float>(x);
  }
  const RayTracer tracer(FarSquare());
  Image visibility, cosine;
  ProxySunVisibility(tracer, lighting, sun, 1e-4, &visibility, &cosine);
  for (int x = 0; x < n; ++x) {
    const bool sunward = cosines[x] > kGrazingSunCosine;
    EXPECT_EQ(visibility.at(x, 0), sunward ? 1.0f : 0.0f) << "n·ω = " << cosines[x];
    EXPECT_FLOAT_EQ(cosine.at(x, 0), sunward ? cosines[x] : 0.0f) << "n·ω = " << cosines[x];
  }
  // The two plainly sun-facing pixels keep their cosine; the edge-on ones are all attached shadow.
  EXPECT_EQ(visibility.at(5, 0), 1.0f);
  EXPECT_EQ(visibility.at(3, 0), 0.0f);
  EXPECT_EQ(visibility.at(1, 0), 0.0f);
}

}  // namespace
}  // namespace sunshift
