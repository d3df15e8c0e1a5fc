#include "lighting/irradiance.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "testing/env.h"

#include <cmath>

namespace sunshift {
namespace {

using testing::ConstantEnv;

// The six faces of the cube [-1, 1]^3 (12 triangles, 8 vertices) plus one unreferenced probe
// vertex at `probe`; the probe's normal is given to the irradiance stage directly.
Mesh BoxWithProbe(const Eigen::Vector3f& probe) {
  Mesh mesh;
  mesh.vertices.resize(9, 3);
  for (int i = 0; i < 8; ++i)
    mesh.vertices.row(i) << (i & 1 ? 1.f : -1.f), (i & 2 ? 1.f : -1.f), (i & 4 ? 1.f : -1.f);
  mesh.vertices.row(8) = probe.transpose();
  mesh.triangles.resize(12, 3);
  mesh.triangles << 0, 2, 1, 1, 2, 3,  // z = -1
      4, 5, 6, 5, 7, 6,                // z = +1
      0, 1, 4, 1, 5, 4,                // y = -1
      2, 6, 3, 3, 6, 7,                // y = +1
      0, 4, 2, 2, 4, 6,                // x = -1
      1, 3, 5, 3, 7, 5;                // x = +1
  return mesh;
}

// A horizontal square [-1, 1]^2 at z = 0 plus a probe vertex at its centre, just above it.
Mesh FloorWithProbe() {
  Mesh mesh;
  mesh.vertices.resize(5, 3);
  mesh.vertices << -1, -1, 0, 1, -1, 0, 1, 1, 0, -1, 1, 0, 0, 0, 0;
  mesh.triangles.resize(2, 3);
  mesh.triangles << 0, 1, 2, 0, 2, 3;
  return mesh;
}

Points3f Normals(Eigen::Index n, const Eigen::Vector3f& normal) {
  Points3f normals(n, 3);
  for (Eigen::Index i = 0; i < n; ++i) normals.row(i) = normal.transpose();
  return normals;
}

const Eigen::Vector3d kSun = Eigen::Vector3d(0.3, -0.2, 0.9).normalized();

TEST(VertexIrradiance, ConstantSkyGivesAnUnoccludedHorizontalVertexSkyShadingL) {
  const Mesh mesh = FloorWithProbe();
  const RayTracer tracer(mesh);
  const Eigen::Vector3f sky(0.2f, 0.3f, 0.5f);
  const Points3f radiance = Points3f::Constant(5, 3, 0.4f);
  const VertexIrradiance out = ComputeVertexIrradiance(tracer, Normals(5, Eigen::Vector3f::UnitZ()), radiance,
                                                       std::vector<int>(5, 1), ConstantEnv(sky), kSun);
  // Cosine-weighted rays from the probe all leave into the upper hemisphere: E/π = L exactly.
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(out.sky_shading(4, c), sky[c], 1e-6f);
    EXPECT_NEAR(out.indirect_shading(4, c), 0.0f, 1e-7f);
  }
  EXPECT_EQ(out.sun_visibility[4], 1.0f);
  EXPECT_NEAR(out.sun_cosine[4], kSun.z(), 1e-6);
}

TEST(VertexIrradiance, ClosedBoxGetsNoSkyAndTheWallsRadianceAsIndirect) {
  const Mesh mesh = BoxWithProbe(Eigen::Vector3f(0.1f, -0.2f, -0.9f));
  const RayTracer tracer(mesh);
  const Eigen::Vector3f wall(0.25f, 0.5f, 0.125f);
  Points3f radiance(9, 3);
  for (int v = 0; v < 9; ++v) radiance.row(v) = wall.transpose();
  std::vector<int> seen(9, 1);
  seen[8] = 0;  // the probe is not on a surface
  const Points3f normals = Normals(9, Eigen::Vector3f::UnitZ());
  const VertexIrradiance out =
      ComputeVertexIrradiance(tracer, normals, radiance, seen, ConstantEnv(Eigen::Vector3f(1.f, 1.f, 1.f)), kSun);
  // Every ray hits a wall of radiance `wall`: S_sky = 0, S_ind = wall (Lambertian walls send the
  // same radiance in every direction), the sun is blocked.
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(out.sky_shading(8, c), 0.0f);
    EXPECT_NEAR(out.indirect_shading(8, c), wall[c], 1e-6f);
  }
  EXPECT_EQ(out.sun_visibility[8], 0.0f);

  // The thesis' attenuation by the cosine at the contributing surface can only lower it.
  IrradianceOptions attenuated;
  attenuated.attenuate_indirect = true;
  const VertexIrradiance low = ComputeVertexIrradiance(tracer, normals, radiance, seen,
                                                       ConstantEnv(Eigen::Vector3f(1.f, 1.f, 1.f)), kSun, attenuated);
  for (int c = 0; c < 3; ++c) {
    EXPECT_LT(low.indirect_shading(8, c), 0.95f * wall[c]);
    EXPECT_GT(low.indirect_shading(8, c), 0.3f * wall[c]);
  }
}

TEST(VertexIrradiance, NonSkyTexelsCountAsIndirectAndSameSeedSameResult) {
  const Mesh mesh = FloorWithProbe();
  const RayTracer tracer(mesh);
  const Eigen::Vector3f distant(0.1f, 0.2f, 0.3f);
  const Points3f radiance = Points3f::Constant(5, 3, 0.4f);
  const EnvironmentMap env = ConstantEnv(distant, /*sky_above=*/false);
  const Points3f normals = Normals(5, Eigen::Vector3f::UnitZ());
  const VertexIrradiance a = ComputeVertexIrradiance(tracer, normals, radiance, std::vector<int>(5, 1), env, kSun);
  const VertexIrradiance b = ComputeVertexIrradiance(tracer, normals, radiance, std::vector<int>(5, 1), env, kSun);
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(a.sky_shading(4, c), 0.0f);
    EXPECT_NEAR(a.indirect_shading(4, c), distant[c], 1e-6f);
  }
  EXPECT_TRUE(a.indirect_shading.isApprox(b.indirect_shading, 0.0f));
}

// Below-horizon fill: ground texels observed in one band, the rest unknown, bright sky above.
TEST(EnvShadingGather, IsTheVertexEstimatorAndDoesNotDependOnTheBatch) {
  // A probe in a half-open box (floor and one wall): sky and indirect both non-zero.
  Mesh mesh;
  mesh.vertices.resize(8, 3);
  mesh.vertices << -1, -1, 0, 1, -1, 0, 1, 1, 0, -1, 1, 0, -1, 1, 1, 1, 1, 1, 0.2f, 0.1f, 0.01f, -0.3f, 0.5f, 0.02f;
  mesh.triangles.resize(4, 3);
  mesh.triangles << 0, 1, 2, 0, 2, 3, 3, 2, 5, 3, 5, 4;
  const RayTracer tracer(mesh);
  Points3f radiance = Points3f::Constant(8, 3, 0.3f);
  radiance.row(4) << 0.6f, 0.5f, 0.2f;
  const std::vector<int> seen(8, 1);
  const Points3f normals = Normals(8, Eigen::Vector3f::UnitZ());
  const EnvironmentMap env = ConstantEnv(Eigen::Vector3f(0.2f, 0.3f, 0.5f));
  const VertexIrradiance vertex = ComputeVertexIrradiance(tracer, normals, radiance, seen, env, kSun);
  const float offset = RayOffset(mesh, IrradianceOptions().ray_offset);
  Points3f origins(2, 3);
  origins.row(0) = mesh.vertices.row(6) + offset * normals.row(6);
  origins.row(1) = mesh.vertices.row(7) + offset * normals.row(7);
  const Points3f up = Normals(2, Eigen::Vector3f::UnitZ());
  const EnvShadingSamples both = GatherEnvShading(tracer, origins, up, {6, 7}, radiance, seen, env);
  Points3f reversed(2, 3);
  reversed.row(0) = origins.row(1);
  reversed.row(1) = origins.row(0);
  const EnvShadingSamples swapped = GatherEnvShading(tracer, reversed, up, {7, 6}, radiance, seen, env);
  EXPECT_EQ(both.rays_traced, 2u * 256u);
  for (int c = 0; c < 3; ++c) {
    for (int k = 0; k < 2; ++k) {  // the vertex path is this estimator with stream = vertex index
      EXPECT_EQ(both.sky_shading(k, c), vertex.sky_shading(6 + k, c));
      EXPECT_EQ(both.indirect_shading(k, c), vertex.indirect_shading(6 + k, c));
      EXPECT_EQ(swapped.sky_shading(1 - k, c), both.sky_shading(k, c));
      EXPECT_EQ(swapped.indirect_shading(1 - k, c), both.indirect_shading(k, c));
    }
    EXPECT_GT(both.sky_shading(0, c), 0.0f);
    EXPECT_GT(both.indirect_shading(0, c), 0.0f);
  }
  EXPECT_THROW(GatherEnvShading(tracer, origins, up, {6}, radiance, seen, env), InternalError);
}

TEST(FillBelowHorizon, SkyDoesNotLeakIntoTheGround) {
  EnvironmentMap env;
  env.width = 64;
  env.height = 32;
  env.radiance.Resize(env.width, env.height, 3);
  env.sky.Resize(env.width, env.height, 1, 0);
  env.observed.Resize(env.width, env.height, 1, 0);
  const Eigen::Vector3f sky(0.2f, 0.3f, 0.9f), ground(0.05f, 0.06f, 0.04f);
  for (int y = 0; y < env.height; ++y)
    for (int x = 0; x < env.width; ++x) {
      const bool above = env.Direction(x, y).z() > 0.0;
      // Distant ground seen just below the horizon in half the azimuths; a bright patch seen
      // steeply down (through a hole of the proxy), which is not distant and must be refilled.
      const bool band = y == env.height / 2 && x < env.width / 2;
      const bool hole = y == env.height - 6 && x > 40 && x < 44;
      const Eigen::Vector3f value = above ? sky : band ? ground : hole ? Eigen::Vector3f(0.5f, 0.5f, 0.4f)
                                                                        : Eigen::Vector3f::Zero();
      for (int c = 0; c < 3; ++c) env.radiance.at(x, y, c) = value[c];
      env.sky.at(x, y) = above;
      env.observed.at(x, y) = above || band || hole;
    }
  EnvMapOptions options;
  options.diffusion_tolerance = 1e-7;
  FillBelowHorizon(&env, Eigen::Vector3d::Constant(0.5), options);
  // The only boundary below the horizon is the distant-ground band: the harmonic fill is that
  // constant, over the hole's texels too.
  for (int y = env.height / 2; y < env.height; ++y)
    for (int x = 0; x < env.width; ++x)
      for (int c = 0; c < 3; ++c) ASSERT_NEAR(env.radiance.at(x, y, c), ground[c], 1e-4f) << x << "," << y;
  for (int c = 0; c < 3; ++c) EXPECT_EQ(env.radiance.at(3, 2, c), sky[c]);  // sky untouched
  EXPECT_LT(env.diffusion_residual, 1e-7);
  EXPECT_GT(env.diffusion_iterations, 0);
  EXPECT_TRUE(env.diffusion_converged);
}

// The fill reports whether it converged: two ground values seen in opposite halves of the horizon
// need many sweeps; capped at 3 it stops above the tolerance, says so, and gives its last residual.
TEST(FillBelowHorizon, ReportsWhetherItConverged) {
  EnvironmentMap env;
  env.width = 64;
  env.height = 32;
  env.radiance.Resize(env.width, env.height, 3);
  env.sky.Resize(env.width, env.height, 1, 0);
  env.observed.Resize(env.width, env.height, 1, 0);
  for (int y = 0; y < env.height; ++y)
    for (int x = 0; x < env.width; ++x) {
      env.sky.at(x, y) = env.Direction(x, y).z() > 0.0;
      env.observed.at(x, y) = env.sky.at(x, y) || y == env.height / 2;
      for (int c = 0; c < 3; ++c)
        env.radiance.at(x, y, c) = env.sky.at(x, y) ? 0.8f : y == env.height / 2 ? (x < env.width / 2 ? 0.1f : 0.5f) : 0.0f;
    }
  EnvironmentMap capped = env;
  EnvMapOptions options;
  options.diffusion_max_iterations = 3;
  FillBelowHorizon(&capped, Eigen::Vector3d::Constant(0.5), options);
  EXPECT_EQ(capped.diffusion_iterations, 3);
  EXPECT_FALSE(capped.diffusion_converged);
  EXPECT_GT(capped.diffusion_residual, options.diffusion_tolerance);
  EXPECT_TRUE(std::isfinite(capped.diffusion_residual));
  FillBelowHorizon(&env, Eigen::Vector3d::Constant(0.5));
  EXPECT_TRUE(env.diffusion_converged);
  EXPECT_GT(env.diffusion_iterations, 3);
  EXPECT_LT(env.diffusion_iterations, EnvMapOptions().diffusion_max_iterations);
  EXPECT_LT(env.diffusion_residual, EnvMapOptions().diffusion_tolerance);
}

TEST(FillBelowHorizon, NoKnownGroundUsesTheFallback) {
  EnvironmentMap env;
  env.width = 16;
  env.height = 8;
  env.radiance.Resize(env.width, env.height, 3, 0.7f);
  env.sky.Resize(env.width, env.height, 1, 0);
  env.observed.Resize(env.width, env.height, 1, 0);
  for (int y = 0; y < env.height; ++y)
    for (int x = 0; x < env.width; ++x) env.sky.at(x, y) = env.Direction(x, y).z() > 0.0;
  FillBelowHorizon(&env, Eigen::Vector3d(0.1, 0.2, 0.3));
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(env.radiance.at(5, 7, c), 0.1f * (c + 1), 1e-6f);
  EXPECT_TRUE(std::isfinite(env.diffusion_residual));
}

}  // namespace
}  // namespace sunshift
