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

VertexIrradiance ComputeVertexIrradiance(const RayTracer& tracer, const Points3f& vertex_normals,
                                         const Points3f& vertex_radiance, const std::vector<int>& view_count,
                                         const EnvironmentMap& env, const Eigen::Vector3d& sun_direction,
                                         const IrradianceOptions& options, const Progress& progress) {
  const Mesh& mesh = tracer.mesh();
  const Eigen::Index n = mesh.vertices.rows();
  if (vertex_normals.rows() != n || vertex_radiance.rows() != n || static_cast<Eigen::Index>(view_count.size()) != n)
    throw InternalError("per-vertex arrays must match the mesh");
  if (options.rays_per_vertex < 1) throw Error("rays_per_vertex must be at least 1");
  const int nx = std::max(1, static_cast<int>(std::sqrt(static_cast<double>(options.rays_per_vertex))));
  const int ny = (options.rays_per_vertex + nx - 1) / nx;
  const int rays = nx * ny;  // stratified: nx x ny cells of the unit square
  const Eigen::Vector3f lo = mesh.vertices.colwise().minCoeff().transpose();
  const Eigen::Vector3f hi = mesh.vertices.colwise().maxCoeff().transpose();
  const float offset = static_cast<float>(options.ray_offset) * std::max((hi - lo).norm(), 1e-6f);

  // Fallback radiance of unseen proxy surfaces: the median of the seen vertices' luminance-sorted values.
  Eigen::Vector3f fallback = Eigen::Vector3f::Zero();
  {
    std::vector<std::pair<float, Eigen::Index>> seen;
    for (Eigen::Index v = 0; v < n; ++v)
      if (view_count[static_cast<size_t>(v)] > 0) seen.push_back({vertex_radiance.row(v).sum(), v});
    if (!seen.empty()) {
      std::nth_element(seen.begin(), seen.begin() + seen.size() / 2, seen.end(),
                       [](const auto& a, const auto& b) { return a.first < b.first; });
      fallback = vertex_radiance.row(seen[seen.size() / 2].second).transpose();
    }
  }

  VertexIrradiance out;
  out.sky_shading = Points3f::Zero(n, 3);
  out.indirect_shading = Points3f::Zero(n, 3);
  out.sun_visibility.assign(static_cast<size_t>(n), 0.0f);
  out.sun_cosine.assign(static_cast<size_t>(n), 0.0f);

  // Vertices in chunks: one ray batch per chunk bounds memory; progress between chunks.
  const Eigen::Index chunk = std::max<Eigen::Index>(1, (1 << 19) / rays);
  for (Eigen::Index begin = 0; begin < n; begin += chunk) {
    progress.Report("irradiance", static_cast<double>(begin) / n);
    const Eigen::Index end = std::min(n, begin + chunk);
    const Eigen::Index count = end - begin;
    RayBatch hemisphere;
    hemisphere.origins.resize(count * rays, 3);
    hemisphere.directions.resize(count * rays, 3);
    RayBatch sun;
    sun.origins.resize(count, 3);
    sun.directions.resize(count, 3);
    for (Eigen::Index v = begin; v < end; ++v) {
      const Eigen::Index local = v - begin;
      const Eigen::Vector3d normal = vertex_normals.row(v).cast<double>().transpose();
      const bool has_normal = normal.squaredNorm() > 0.5;
      const Eigen::Vector3d origin = mesh.vertices.row(v).cast<double>().transpose() + offset * normal;
      Eigen::Vector3d t, b;
      Basis(has_normal ? normal : Eigen::Vector3d::UnitZ(), &t, &b);
      SplitMix64 rng{options.seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(v)};
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
          // Malley's method on a jittered stratum: cosine-weighted directions, pdf = cos / pi.
          const double u1 = (j + rng.Uniform()) / ny, u2 = (i + rng.Uniform()) / nx;
          const double r = std::sqrt(u1), phi = 2.0 * kPi * u2;
          const Eigen::Vector3d d = r * std::cos(phi) * t + r * std::sin(phi) * b + std::sqrt(std::max(0.0, 1.0 - u1)) *
                                    (has_normal ? normal : Eigen::Vector3d::UnitZ());
          const Eigen::Index row = local * rays + j * nx + i;
          hemisphere.origins.row(row) = origin.cast<float>().transpose();
          hemisphere.directions.row(row) = d.cast<float>().transpose();
        }
      sun.origins.row(local) = origin.cast<float>().transpose();
      sun.directions.row(local) = sun_direction.cast<float>().transpose();
      out.sun_cosine[static_cast<size_t>(v)] = has_normal ? static_cast<float>(std::max(0.0, normal.dot(sun_direction))) : 0.0f;
    }
    const HitBatch hits = tracer.Intersect(hemisphere);
    const std::vector<uint8_t> sun_blocked = tracer.Occluded(sun);
    out.rays_traced += static_cast<size_t>(hemisphere.origins.rows() + sun.origins.rows());
    for (Eigen::Index v = begin; v < end; ++v) {
      const Eigen::Index local = v - begin;
      if (vertex_normals.row(v).squaredNorm() < 0.5) continue;  // unreferenced vertex: no shading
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
      out.sun_visibility[static_cast<size_t>(v)] =
          out.sun_cosine[static_cast<size_t>(v)] > 0.0f && !sun_blocked[static_cast<size_t>(local)] ? 1.0f : 0.0f;
    }
  }
  progress.Report("irradiance", 1.0);
  return out;
}

}  // namespace sunshift
