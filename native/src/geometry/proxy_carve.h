// Sun-ray free-space carving of the proxy (session 9, `decompose --carve-proxy`, off by default;
// docs/labelling.md "Session 9: sun-ray carving of the proxy"). Shadow carving (Savarese et al.)
// with the thesis' lit-ray test (§4.1.2): a surface point the photos see confidently lit has nothing
// opaque between it and the sun, so the segment from it towards the sun is empty space
// (geometry/free_space.h). The first pass's final visibility gives those segments for every view;
// a voxel grid over the proxy's bounds accumulates them with the *support* of the confidently
// shadowed pixels (the first stretch of proxy their sun ray enters holds the occluder), and each proxy
// vertex whose inside is free moves inward along its normal to the first point that is not, capped
// (max_offset_m, and half the proxy's thickness along −n: a slab crossed right through collapses onto
// its middle, it is never turned inside out). The offsets are denoised by session 8's screened
// graph-Laplacian solve (geometry/proxy_refine.h) and never exceed a vertex's own free depth, so
// material the evidence does not show free is never removed. Only vertices move: the topology
// (the fused pergola slats, closed recesses) stays.
//
// Sun rays are parallel: they see the scene in one direction only. Carving shrinks a blob to the
// true occluder's extrusion along the sun (its shadow volume), not along the sun's own direction.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>

#include "core/image.h"
#include "geometry/camera.h"
#include "geometry/free_space.h"
#include "geometry/mesh.h"
#include "geometry/proxy_refine.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"

namespace sunshift {

struct SunEvidenceOptions {
  float lit_v = 0.95f;            // final v >= this: confidently lit, a free segment towards the sun
  float shadow_v = 0.05f;         // final v <= this: confidently shadowed, support where its sun ray meets the proxy
  double min_sun_cosine = 0.15;   // the pixel's proxy normal · sun: grazing and turned-away pixels give nothing
  double start_offset_m = 0.06;   // a segment starts this far from the pixel's proxy point, along the sun
  double support_depth_m = 0.30;  // a support segment: from the proxy hit, this far on along the sun
  // A confidently lit pixel is lit over its whole footprint: subpixel² parallel rays across it
  // (sub-pixel camera rays met with the proxy's tangent plane), so the rays are denser than the
  // voxels; 1 = the pixel's centre only.
  int subpixel = 3;
};

struct SunEvidence {
  FreeSegments free;     // lit pixels: points of the footprint (+ offset) -> where the sun ray leaves `bounds`
  FreeSegments support;  // shadowed pixels whose sun ray hits the proxy: the hit -> support_depth_m on
  size_t lit_pixels = 0, shadow_pixels = 0;
  size_t grazing_pixels = 0;     // confident but not sun-facing enough: skipped
  size_t nonfinite_pixels = 0;   // v or the proxy point not finite: skipped
  size_t shadow_without_hit = 0; // confidently shadowed, the proxy does not block the sun there
};

// One view's sun-ray evidence. `visibility` (1 channel, the camera's size) is the first pass's final
// v; `valid` (empty = all) masks clipped pixels; `sun_direction` points towards the sun (any length
// > 0); `bounds` is where free segments end (the carving grid's box). Throws Error for mismatched
// sizes or a zero sun direction.
SunEvidence SunFreeSegments(const RayTracer& tracer, const Camera& camera, const ViewMaps& maps, const Image& visibility,
                            const Mask& valid,
                            const Eigen::Vector3d& sun_direction, const Eigen::AlignedBox3d& bounds, int view,
                            const SunEvidenceOptions& options = {});

struct CarveOptions {
  // Grid spacing. The grid spans the proxy's bounds but holds counts only in the blocks of 8³ voxels
  // the vertices' inward probes reach (the spacing grows by 10 % steps only if the bounds need more
  // than 16 M blocks).
  double voxel_m = 0.02;
  size_t max_voxels = size_t{24} << 20;  // allocated voxels, two float counts each: 192 MiB at most
  double min_free = 2.0;          // a voxel is free with at least this much free weight ...
  double support_ratio = 1.0;     // ... and free >= support_ratio × support weight
  double max_offset_m = 0.50;     // cap of a vertex's inward move
  // The offsets' denoising (λ, μ, CG tolerance and cap); λ = 0.2, lighter than the refinement's 1:
  // the result is clamped to each vertex's own free depth, so smoothing only ever takes material back.
  ScreenedSmoothing smoothing{0.2, 1e-3, 1e-8, 2000};
};

// Padding of the grid around the mesh's bounding box, in voxels.
inline constexpr int kCarveGridPadding = 2;

struct CarveReport {
  double voxel_m = 0;
  Eigen::Vector3i grid = Eigen::Vector3i::Zero();
  size_t memory_bytes = 0;
  size_t evidence_segments = 0, support_segments = 0;  // used (finite, weight > 0)
  size_t rejected_segments = 0;                        // non-finite or weight <= 0
  size_t evidence_voxels = 0;      // voxels with any free weight
  size_t free_voxels = 0;          // voxels that pass the free test
  size_t protected_voxels = 0;     // free weight >= min_free but outweighed by support
  size_t tested_vertices = 0;      // with a normal
  size_t free_vertices = 0;        // the point just inside them is free
  size_t moved_vertices = 0;       // final offset >= 5 mm
  size_t capped_by_thickness = 0;  // free down to half the proxy's thickness
  size_t capped_by_max = 0;        // free down to max_offset_m
  double median_offset_m = 0, p95_offset_m = 0, max_offset_m = 0;  // over the moved vertices
  double mean_offset_m = 0;        // over all vertices
  SmoothingSolve solve;
  double seconds = 0;
};

// Moves mesh vertices inward where `evidence` (free segments of any source: sun rays, camera rays)
// shows the space inside them empty and `support` does not outweigh it. Empty evidence returns the
// mesh unchanged (bit-identical). Throws Error for an invalid mesh or options out of range; segments
// with non-finite ends or weight are skipped (counted in the report).
Mesh CarveProxy(const Mesh& mesh, const FreeSegments& evidence, const FreeSegments& support,
                const CarveOptions& options = {}, CarveReport* report = nullptr);

// The box free segments end at: the mesh's bounding box padded as the carving grid is.
Eigen::AlignedBox3d CarveBounds(const Mesh& mesh, const CarveOptions& options = {});

}  // namespace sunshift
