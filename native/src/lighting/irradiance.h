// Stage 3, irradiance (thesis §3.2, DESIGN.md stage 3): per vertex, sky and indirect shading by
// cosine-weighted stratified hemisphere rays through the proxy and the environment map, and the
// proxy's sun visibility ṽ by one ray towards the sun.
#pragma once

#include <cstdint>
#include <vector>

#include "core/progress.h"
#include "geometry/raytracer.h"
#include "lighting/envmap.h"

namespace sunshift {

struct IrradianceOptions {
  int rays_per_vertex = 256;  // stratified 16 x 16; chosen from the error-vs-rays curve (bench/)
  uint64_t seed = 1;          // same seed, same shading: sampling is a pure function of vertex and seed
  double ray_offset = 1e-4;   // ray origin offset along the normal, fraction of the bbox diagonal
  // Thesis §3.2 "compensating for superfluous indirect light": scale the radiance of a proxy hit
  // by the cosine at the contributing surface. Off by default: the radiance a Lambertian surface
  // sends is the same in every direction, so the factor is a pure loss unless the proxy has
  // spurious grazing geometry. Measured on samples/courtyard (bench/lighting.py, true sky, 256
  // rays): per-vertex S_ind bias against GT -34/-37/-30 % (R/G/B) with it, +8/+5/+18 % without.
  bool attenuate_indirect = false;
  bool compute_indirect = true;  // "model only what a scene needs": false skips proxy bounces
};

struct VertexIrradiance {
  Points3f sky_shading;               // S_sky, irradiance / pi, per vertex
  Points3f indirect_shading;          // S_ind, irradiance / pi, per vertex
  std::vector<float> sun_visibility;  // ṽ: 1 lit, 0 in cast or attached shadow of the proxy
  std::vector<float> sun_cosine;      // max(0, n · ω_sun)
  size_t rays_traced = 0;
};

// vertex_radiance: the gathered medians (0 rows allowed for unseen vertices, see view_count).
VertexIrradiance ComputeVertexIrradiance(const RayTracer& tracer, const Points3f& vertex_normals,
                                         const Points3f& vertex_radiance, const std::vector<int>& view_count,
                                         const EnvironmentMap& env, const Eigen::Vector3d& sun_direction,
                                         const IrradianceOptions& options = {},
                                         const Progress& progress = Progress());

// Stage 3's hemisphere estimator at arbitrary points (ComputeVertexIrradiance is this at the
// vertices; the band S_env before stage 7, intrinsic/band_env.h, at pixels): S_sky and S_ind of each point from
// options.rays_per_vertex cosine-weighted stratified rays through the proxy and the environment,
// seeded by (options.seed, streams[i]) so a point's value does not depend on the batch it is in.
// origins are already offset along the normal; a point whose normal is shorter than 0.7 gets 0.
struct EnvShadingSamples {
  Points3f sky_shading;       // S_sky, irradiance / pi, per point
  Points3f indirect_shading;  // S_ind, irradiance / pi, per point
  size_t rays_traced = 0;
};
EnvShadingSamples GatherEnvShading(const RayTracer& tracer, const Points3f& origins, const Points3f& normals,
                                   const std::vector<uint64_t>& streams, const Points3f& vertex_radiance,
                                   const std::vector<int>& view_count, const EnvironmentMap& env,
                                   const IrradianceOptions& options = {});

// The ray-origin offset of stage 3: `fraction` of the proxy's bounding-box diagonal.
float RayOffset(const Mesh& mesh, double fraction);

// Radiance leaving a proxy hit, interpolated from the vertices that were seen (unseen vertices
// carry no information); `fallback` when none of the three was seen.
Eigen::Vector3f HitRadiance(const Mesh& mesh, const Points3f& vertex_radiance, const std::vector<int>& view_count,
                            int triangle, const Eigen::Vector3f& barycentric, const Eigen::Vector3f& fallback);

}  // namespace sunshift
