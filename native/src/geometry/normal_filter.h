// The proxy's vertex normals, the one place decompose (gather, irradiance, the per-pixel cosine),
// the casters and relight take them from: area-weighted vertex normals of the triangles, optionally
// of triangle normals first denoised by bilateral normal filtering (Zheng, Fu, Au & Tai, "Bilateral
// normal filtering for mesh denoising", IEEE TVCG 17(10), 2011, eq. 5: the normals only, the
// vertices are not moved). A multi-view-stereo proxy's vertices carry noise along the normal (the
// courtyard's level-2 proxy: σ = 2 cm on ~8 cm triangles), which tilts every triangle by degrees
// and flips the sign of n · ω on walls the sun grazes; the range kernel keeps corners.
#pragma once

#include "geometry/mesh.h"

namespace sunshift {

struct NormalFilterOptions {
  // Jacobi iterations of the filter (the cap); 0 = off: the raw triangles' normals.
  int iterations = 0;
  // Stop early when no triangle normal moved more than this in one iteration (degrees).
  double tolerance_deg = 0.01;
  // Range kernel exp(-|n_i - n_j|² / 2σ_r²) with σ_r = 2 sin(range_sigma_deg / 2), the chord of
  // this angle: faces turned much more than it (a box corner's 90°) hardly mix. Zheng et al. use
  // σ_r in 0.2-0.6 (12-35°).
  double range_sigma_deg = 25.0;
  // Faces turned more than this from face i get weight 0 instead of the Gaussian's tail (at 90°,
  // e^-5.4 ≈ 0.005 per face, times the area ratio of a wall triangle to a post's): a corner's other
  // side is another surface, not noise. Without the cut, a flat wall next to a corner tilted by
  // ~0.2° in 5 iterations, enough to turn an edge-on wall (n·ω = 0) sun-facing (kGrazingSunCosine
  // is 0.06°). 2σ_r: the level-2 proxy's per-triangle noise (~15-20°) stays well inside.
  double range_cutoff_deg = 50.0;
  // Spatial kernel exp(-|c_i - c_j|² / 2σ_s²) over the faces sharing a vertex with face i, with
  // σ_s = this × the mean distance between the centroids of edge-adjacent faces (Zheng et al.'s σ_c).
  double spatial_sigma_scale = 1.0;
};

struct NormalFilterReport {
  int iterations = 0;           // iterations run
  bool converged = true;        // the last iteration moved no normal more than tolerance_deg
  double last_change_deg = 0;   // the largest normal change of the last iteration run (the residual)
  double spatial_sigma_m = 0;   // σ_s used
  size_t degenerate_triangles = 0;  // zero-area triangles: zero normal, weight 0, left as they are
};

// Unit geometric normal per triangle after `options.iterations` of bilateral filtering (0 for
// degenerate triangles). With iterations = 0 this is TriangleNormals(mesh).
Points3f FilteredTriangleNormals(const Mesh& mesh, const NormalFilterOptions& options,
                                 NormalFilterReport* report = nullptr);

// Area-weighted unit vertex normals (0 for unreferenced vertices or where the faces cancel) from the
// filtered triangle normals; with iterations = 0 from the raw triangles, as before the filter.
Points3f VertexNormals(const Mesh& mesh, const NormalFilterOptions& options = {},
                       NormalFilterReport* report = nullptr);

}  // namespace sunshift
