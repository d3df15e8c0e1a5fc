// Proxy refinement (a pre-stage of stage 1, off by default; docs/labelling.md "Session 8: proxy
// refinement"): moves each proxy vertex along its own normal to where the photos agree. A
// multi-view-stereo proxy is fattened (voxel remesh + inflation: posts, beams, trunks) and blobby
// (vegetation as a hull or a sphere); the photos of one lighting condition see a Lambertian point with
// the same colour from every view whatever its shadow, so the offset along the normal that makes the
// views' colours agree is the surface (a plane sweep per vertex, as in PMVS / Furukawa & Ponce 2010,
// restricted to the normal). Only vertices move: the topology (fused slats, closed recesses) stays.
//
// Per round: visibility from the current mesh (stage 1's gather: depth test, grazing and
// discontinuity rejection); per vertex seen by >= min_views views, candidate offsets d in [-D, +D]
// (cumulative over rounds) at step_m, cost = brightness-normalised colour variance across the views of
// a 3x3 patch in the vertex's tangent plane (1-pixel spacing of its closest view); the best offset and
// a confidence (how much deeper the minimum is than the mean cost); then the offsets are smoothed
// by a screened graph-Laplacian solve (W + μI + λL) x = W d (conjugate gradients, tolerance and
// iteration cap below, residual reported) and applied.
//
// Measured (docs/labelling.md "Session 8: proxy refinement"): it moves a fattened sphere onto the
// surface in the tests' 96x72 renders, but on the courtyard's 320x240 photos (~4 cm per pixel)
// the photo-consistency minimum is not where the surface is (on the exact level-0 geometry it lies
// within 1 cm of it for 19 % of the vertices): +0.0035 F1 at level 2, losses at level 0. Off.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "geometry/mesh.h"
#include "io/scene.h"
#include "lighting/gather.h"

namespace sunshift {

struct ProxyRefineOptions {
  bool enabled = false;          // decompose --refine-proxy
  int rounds = 3;                // search + smooth + move, visibility re-traced before each
  double max_offset_m = 0.10;    // |total offset| of a vertex along its normal (D)
  double step_m = 0.01;          // candidate spacing along the normal
  // Vertices seen by fewer views keep their position and anchor the smoothing at offset 0 (weight 1).
  int min_views = 2;
  // Smoothness weight λ of Σ_edges (x_i − x_j)² against Σ w_i (x_i − d_i)², w_i ∈ [0, 1] the
  // confidence; μ pulls unconstrained components (no confident vertex) to offset 0.
  double smoothness = 1.0;
  double screening = 1e-3;
  double cg_tolerance = 1e-8;    // relative residual |b − Ax| / |b| of the smoothing solve
  int cg_max_iterations = 2000;
  // The colour variance is divided by |mean|² + this² (linear radiance): dark pixels are not
  // favoured, and a black patch (0/0) is not perfect agreement.
  double brightness_floor = 1e-3;
  int patch_radius = 1;          // the patch is (2r+1)² points at the closest view's pixel spacing
  GatherOptions visibility;      // which views see a vertex (stage 1's test)
};

struct ProxyRefineRound {
  size_t searched_vertices = 0;   // seen by >= min_views views, with a normal
  size_t confident_vertices = 0;  // confidence > 0 (a minimum below the mean cost)
  double mean_cost_at_zero = 0;   // mean photo cost at the current position over searched vertices
  double mean_cost_at_best = 0;   // ... at each vertex's best candidate
  double mean_abs_offset_m = 0;   // |x| after smoothing, over searched vertices
  double p95_abs_offset_m = 0;
  double max_abs_offset_m = 0;
  double mean_signed_offset_m = 0;  // < 0: the mesh shrank along its normals
  int cg_iterations = 0;
  double cg_residual = 0;         // relative residual reached
  bool cg_converged = false;
  double seconds = 0;
};

struct ProxyRefineResult {
  Mesh mesh;                          // the input's triangles and colours, moved vertices
  std::vector<float> offset_m;        // total offset of each vertex along its (round's) normal
  std::vector<ProxyRefineRound> rounds;
  size_t moved_vertices = 0;          // |total offset| >= step_m / 2
  double mean_abs_offset_m = 0;       // over all vertices
};

// The screened graph-Laplacian smoothing of per-vertex offsets both proxy stages use (this one and
// geometry/proxy_carve.h): (W + μI + λL) x = W d, W = diag(weight), L the mesh's edge graph Laplacian
// (an interior edge counted once per triangle side), by conjugate gradients to a relative residual
// |b − Ax| / |b| of cg_tolerance or cg_max_iterations. W d = 0 gives x = 0 without a solve.
struct ScreenedSmoothing {
  double smoothness = 1.0;  // λ
  double screening = 1e-3;  // μ > 0
  double cg_tolerance = 1e-8;
  int cg_max_iterations = 2000;
};
struct SmoothingSolve {
  int iterations = 0;
  double residual = 0;
  bool converged = false;
};
// Throws Error for sizes that do not match the mesh or options out of range.
Eigen::VectorXd SmoothVertexOffsets(const Mesh& mesh, const Eigen::VectorXd& target, const Eigen::VectorXd& weight,
                                    const ScreenedSmoothing& options, SmoothingSolve* solve = nullptr);

// Throws Error for no views, views without loaded images, or an invalid mesh. Vertices without a
// normal (unreferenced, degenerate neighbourhood) keep their position.
ProxyRefineResult RefineProxy(const Mesh& mesh, const std::vector<View>& views, const ProxyRefineOptions& options);

}  // namespace sunshift
