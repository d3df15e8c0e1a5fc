#include "lighting/irradiance.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;

// SplitMix64: a tiny, well-mixed generator; seeded per vertex so results do not depend on which
// thread traced which vertex.
struct SplitMix64 {
  uint64_t state;
  uint64_t Next() {
    uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double Uniform() { return (Next() >> 11) * (1.0 / 9007199254740992.0); }
};

// Orthonormal basis around n (Duff et al. 2017, "Building an orthonormal basis, revisited").
void Basis(const Eigen::Vector3d& n, Eigen::Vector3d* t, Eigen::Vector3d* b) {
  const double sign = std::copysign(1.0, n.z());
  const double a = -1.0 / (sign + n.z());
  const double bb = n.x() * n.y() * a;
  *t = Eigen::Vector3d(1.0 + sign * n.x() * n.x() * a, sign * bb, -sign * n.x());
  *b = Eigen::Vector3d(bb, sign + n.y() * n.y() * a, -n.y());
}

}  // namespace

Eigen::Vector3f HitRadiance(const Mesh& mesh, const Points3f& vertex_radiance, const std::vector<int>& view_count,
                            int triangle, const Eigen::Vector3f& barycentric, const Eigen::Vector3f& fallback) {
  Eigen::Vector3f value = Eigen::Vector3f::Zero();
  float weight = 0.0f;
  for (int k = 0; k < 3; ++k) {
    const int v = mesh.triangles(triangle, k);
    if (view_count[static_cast<size_t>(v)] == 0) continue;
    value += barycentric[k] * vertex_radiance.row(v).transpose();
    weight += barycentric[k];
  }
  return weight > 1e-6f ? Eigen::Vector3f(value / weight) : fallback;
}

namespace {

// Fallback radiance of unseen proxy surfaces: the median of the seen vertices' luminance-sorted values.
Eigen::Vector3f UnseenSurfaceRadiance(const Points3f& vertex_radiance, const std::vector<int>& view_count) {
  std::vector<std::pair<float, Eigen::Index>> seen;
  for (Eigen::Index v = 0; v < vertex_radiance.rows(); ++v)
    if (view_count[static_cast<size_t>(v)] > 0) seen.push_back({vertex_radiance.row(v).sum(), v});
  if (seen.empty()) return Eigen::Vector3f::Zero();
  std::nth_element(seen.begin(), seen.begin() + seen.size() / 2, seen.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  return vertex_radiance.row(seen[seen.size() / 2].second).transpose();
}

}  // namespace

EnvShadingSamples GatherEnvShading(const RayTracer& tracer, const Points3f& origins, const Points3f& normals,
                                   const std::vector<uint64_t>& streams, const Points3f& vertex_radiance,
                                   const std::vector<int>& view_count, const EnvironmentMap& env,
                                   const IrradianceOptions& options) {
  const Mesh& mesh = tracer.mesh();
  const Eigen::Index n = origins.rows();
  if (normals.rows() != n || static_cast<Eigen::Index>(streams.size()) != n)
    throw InternalError("GatherEnvShading: one normal and one stream per point expected");
  if (vertex_radiance.rows() != mesh.vertices.rows() ||
      static_cast<Eigen::Index>(view_count.size()) != mesh.vertices.rows())
    throw InternalError("per-vertex arrays must match the mesh");
  if (options.rays_per_vertex < 1) throw Error("rays_per_vertex must be at least 1");
  const int nx = std::max(1, static_cast<int>(std::sqrt(static_cast<double>(options.rays_per_vertex))));
  const int ny = (options.rays_per_vertex + nx - 1) / nx;
  const int rays = nx * ny;  // stratified: nx x ny cells of the unit square
  const Eigen::Vector3f fallback = UnseenSurfaceRadiance(vertex_radiance, view_count);

  EnvShadingSamples out;
  out.sky_shading = Points3f::Zero(n, 3);
  out.indirect_shading = Points3f::Zero(n, 3);
  // Points in chunks: one ray batch per chunk bounds memory.
  const Eigen::Index chunk = std::max<Eigen::Index>(1, (1 << 19) / rays);
  for (Eigen::Index begin = 0; begin < n; begin += chunk) {
    const Eigen::Index end = std::min(n, begin + chunk);
    RayBatch hemisphere;
    hemisphere.origins.resize((end - begin) * rays, 3);
    hemisphere.directions.resize((end - begin) * rays, 3);
    for (Eigen::Index v = begin; v < end; ++v) {
      const Eigen::Index local = v - begin;
      const Eigen::Vector3d normal = normals.row(v).cast<double>().transpose();
      const bool has_normal = normal.squaredNorm() > 0.5;
      Eigen::Vector3d t, b;
      Basis(has_normal ? normal : Eigen::Vector3d::UnitZ(), &t, &b);
      SplitMix64 rng{options.seed * 0x9E3779B97F4A7C15ull + streams[static_cast<size_t>(v)]};
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
          // Malley's method on a jittered stratum: cosine-weighted directions, pdf = cos / pi.
          const double u1 = (j + rng.Uniform()) / ny, u2 = (i + rng.Uniform()) / nx;
          const double r = std::sqrt(u1), phi = 2.0 * kPi * u2;
          const Eigen::Vector3d d = r * std::cos(phi) * t + r * std::sin(phi) * b + std::sqrt(std::max(0.0, 1.0 - u1)) *
                                    (has_normal ? normal : Eigen::Vector3d::UnitZ());
          const Eigen::Index row = local * rays + j * nx + i;
          hemisphere.origins.row(row) = origins.row(v);
          hemisphere.directions.row(row) = d.cast<float>().transpose();
        }
    }
    const HitBatch hits = tracer.Intersect(hemisphere);
    out.rays_traced += static_cast<size_t>(hemisphere.origins.rows());
    for (Eigen::Index v = begin; v < end; ++v) {
      const Eigen::Index local = v - begin;
      if (normals.row(v).squaredNorm() < 0.5) continue;  // no normal (unreferenced vertex): no shading
      Eigen::Vector3d sky = Eigen::Vector3d::Zero(), indirect = Eigen::Vector3d::Zero();
      for (int r = 0; r < rays; ++r) {
        const Eigen::Index row = local * rays + r;
        const int triangle = hits.triangle[static_cast<size_t>(row)];
        const Eigen::Vector3d d = hemisphere.directions.row(row).cast<double>().transpose();
        if (triangle >= 0) {
          if (!options.compute_indirect) continue;
          Eigen::Vector3f radiance = HitRadiance(mesh, vertex_radiance, view_count, triangle,
                                                 hits.barycentric.row(row).transpose(), fallback);
          if (options.attenuate_indirect)  // proxy orientation is unreliable: |cos|
            radiance *= std::abs(tracer.triangle_normals().row(triangle).dot(d.cast<float>().transpose()));
          indirect += radiance.cast<double>();
        } else {
          const int texel = env.TexelIndex(d);
          const Eigen::Vector3d radiance = Eigen::Map<const Eigen::Vector3f>(env.radiance.data() + 3 * texel).cast<double>();
          if (env.sky.values()[static_cast<size_t>(texel)])
            sky += radiance;
          else if (options.compute_indirect)
            indirect += radiance;
        }
      }
      // Cosine-weighted estimator of E / pi = (1/pi) ∫ L cos dω: the plain mean of L.
      out.sky_shading.row(v) = (sky / rays).cast<float>().transpose();
      out.indirect_shading.row(v) = (indirect / rays).cast<float>().transpose();
    }
  }
  return out;
}

VertexIrradiance ComputeVertexIrradiance(const RayTracer& tracer, const Points3f& vertex_normals,
                                         const Points3f& vertex_radiance, const std::vector<int>& view_count,
                                         const EnvironmentMap& env, const Eigen::Vector3d& sun_direction,
                                         const IrradianceOptions& options, const Progress& progress) {
  const Mesh& mesh = tracer.mesh();
  const Eigen::Index n = mesh.vertices.rows();
  if (vertex_normals.rows() != n || vertex_radiance.rows() != n || static_cast<Eigen::Index>(view_count.size()) != n)
    throw InternalError("per-vertex arrays must match the mesh");
  if (options.rays_per_vertex < 1) throw Error("rays_per_vertex must be at least 1");
  const float offset = RayOffset(mesh, options.ray_offset);

  VertexIrradiance out;
  out.sky_shading = Points3f::Zero(n, 3);
  out.indirect_shading = Points3f::Zero(n, 3);
  out.sun_visibility.assign(static_cast<size_t>(n), 0.0f);
  out.sun_cosine.assign(static_cast<size_t>(n), 0.0f);

  // Vertices in chunks (progress between chunks); the stream of vertex v is v.
  const Eigen::Index chunk = std::max<Eigen::Index>(1, (1 << 19) / std::max(1, options.rays_per_vertex));
  for (Eigen::Index begin = 0; begin < n; begin += chunk) {
    progress.Report("irradiance", static_cast<double>(begin) / n);
    const Eigen::Index end = std::min(n, begin + chunk);
    const Eigen::Index count = end - begin;
    Points3f origins(count, 3);
    std::vector<uint64_t> streams(static_cast<size_t>(count));
    RayBatch sun;
    sun.origins.resize(count, 3);
    sun.directions.resize(count, 3);
    for (Eigen::Index v = begin; v < end; ++v) {
      const Eigen::Index local = v - begin;
      const Eigen::Vector3d normal = vertex_normals.row(v).cast<double>().transpose();
      const bool has_normal = normal.squaredNorm() > 0.5;
      const Eigen::Vector3d origin = mesh.vertices.row(v).cast<double>().transpose() + offset * normal;
      origins.row(local) = origin.cast<float>().transpose();
      streams[static_cast<size_t>(local)] = static_cast<uint64_t>(v);
      sun.origins.row(local) = origin.cast<float>().transpose();
      sun.directions.row(local) = sun_direction.cast<float>().transpose();
      out.sun_cosine[static_cast<size_t>(v)] = has_normal ? static_cast<float>(std::max(0.0, normal.dot(sun_direction))) : 0.0f;
    }
    const EnvShadingSamples env_shading = GatherEnvShading(tracer, origins, vertex_normals.middleRows(begin, count),
                                                           streams, vertex_radiance, view_count, env, options);
    const std::vector<uint8_t> sun_blocked = tracer.Occluded(sun);
    out.rays_traced += env_shading.rays_traced + static_cast<size_t>(sun.origins.rows());
    out.sky_shading.middleRows(begin, count) = env_shading.sky_shading;
    out.indirect_shading.middleRows(begin, count) = env_shading.indirect_shading;
    for (Eigen::Index v = begin; v < end; ++v) {
      if (vertex_normals.row(v).squaredNorm() < 0.5) continue;  // unreferenced vertex: no shading
      out.sun_visibility[static_cast<size_t>(v)] =
          out.sun_cosine[static_cast<size_t>(v)] > 0.0f && !sun_blocked[static_cast<size_t>(v - begin)] ? 1.0f : 0.0f;
    }
  }
  progress.Report("irradiance", 1.0);
  return out;
}

float RayOffset(const Mesh& mesh, double fraction) {
  if (mesh.vertices.rows() == 0) return 0.0f;
  const Eigen::Vector3f lo = mesh.vertices.colwise().minCoeff().transpose();
  const Eigen::Vector3f hi = mesh.vertices.colwise().maxCoeff().transpose();
  return static_cast<float>(fraction) * std::max((hi - lo).norm(), 1e-6f);
}

}  // namespace sunshift
