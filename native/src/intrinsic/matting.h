// Image-guided propagation by the closed-form matting Laplacian (Levin, Lischinski & Weiss, "A
// Closed-Form Solution to Natural Image Matting", PAMI 30(2), 2008), as stage 6 uses it (thesis
// §3.4.2, DESIGN.md stage 6): penumbra visibility from the tri-map of the binary shadow labels, and
// S_sun, S_sky, S_ind spread from the vertex pixels to all pixels with the photo as guide.
//
// Guide: the LINEAR RGB image, divided by its 99th percentile of max(R, G, B) over the domain.
// Linear because the model α = aᵀI + b per window is exact there for what we propagate: across a
// penumbra I = R·(v·S_sun + S_env) is affine in v at fixed R, and a blend of two colours is affine
// in α; sRGB encoding bends these lines into curves the local affine model cannot follow. The
// normalisation makes ε mean what it means for Levin's [0, 1] images whatever the exposure.
// Solver numbers, the coarse-solve measurements and the chosen defaults: docs/solvers.md.
#pragma once

#include <Eigen/SparseCore>
#include <functional>
#include <string>
#include <vector>

#include "core/image.h"

namespace sunshift {

// ---- Preconditioned conjugate gradients on a block of C right-hand sides ----
// Vectors are n x C row-major (element (i, c) at i * C + c) so one pass over a matrix applies it to
// all columns. Shared by the matting solve and the screened Poisson solver (propagation.h).
using BlockOperator = std::function<void(const std::vector<double>& in, std::vector<double>* out)>;

struct CgResult {
  int iterations = 0;             // iterations run (the slowest column)
  double relative_residual = 0;   // max over columns of the TRUE ‖b − A x‖₂ / ‖b‖₂ (recomputed)
  bool converged = false;         // every column at or below the tolerance
};

// Solves A X = B from the initial X (warm start; zero it for a cold start). `apply` computes A·in,
// `precondition` M⁻¹·in; both symmetric positive (semi-)definite. A column with B = 0 gets X = 0.
// The recursive residual drifts from the true one in long runs: at the end the true residual is
// recomputed and CG restarted from it (at most 3 times) while it is above the tolerance.
CgResult PreconditionedCg(const BlockOperator& apply, const BlockOperator& precondition, int columns,
                          const std::vector<double>& b, std::vector<double>* x, double tolerance,
                          int max_iterations);

// ---- The matting Laplacian ----
struct MattingLaplacian {
  Eigen::SparseMatrix<double, Eigen::RowMajor> matrix;  // n x n over the domain pixels, raster order
  std::vector<int> pixel_of_unknown;                    // y * width + x of each unknown
  std::vector<int> unknown_of_pixel;                    // per pixel: its unknown, -1 outside the domain
  double guide_scale = 1.0;                             // guide values were divided by this
};

// L = Σ_k L_k over the 3x3 windows w_k centred on domain pixels, each restricted to its domain pixels
// inside the image (n_k of them), Levin et al. eq. 12:
//   (L_k)_ij = δ_ij − (1 + (I_i − μ_k)ᵀ (Σ_k + ε/n_k · I₃)⁻¹ (I_j − μ_k)) / n_k.
// Pixels outside the domain are not unknowns and couple to nothing (Neumann-like at mask borders).
// Rows are filled directly (no triplets: 3.5x faster, TOOLCHAIN.md). L·1 = 0 exactly.
// guide: 3 channels, finite inside the domain (Error otherwise).
MattingLaplacian BuildMattingLaplacian(const Image& guide, const Mask& domain, double epsilon);

// ---- Solves ----
struct MattingOptions {
  double epsilon = 1e-5;             // Levin et al. §3 ε on the normalised guide (TOOLCHAIN.md measurement)
  double constraint_weight = 100.0;  // λ, as in Levin et al.'s reference code (solveAlpha: lambda = 100)
  // On ‖b − Aα‖/‖b‖. Measured against tight solves (docs/solvers.md): 1e-4 leaves α off by up to
  // 0.9 (TOOLCHAIN.md saw 0.56); 1e-6 still moves a 1-MP tri-map matte solved at x4 by 0.05 rms;
  // 1e-8 is converged there for +50 % time. PropagationOptions() uses 1e-6, converged there.
  double tolerance = 1e-8;
  int max_iterations = 5000;         // CG iterations (Jacobi-preconditioned)
  // 4: solve at 1/4 resolution and guided-upsample: at 1 MP 30-60x faster than the full solve at
  // 1e-6, about as close as it to a tight full solve, and closer to the true penumbra
  // (docs/solvers.md). 1: full resolution; 2: between. Domain gaps narrower than f pixels are
  // bridged at the coarse level; shadow structures under ~2f pixels are blurred.
  int coarse_factor = 4;
  int warm_start_factor = 4;         // coarse_factor 1 without `initial`: start CG from a x2/x4 coarse
                                     // solve (0: from zero); 4x faster and closer at the same tolerance
  int upsample_radius = 1;           // guided-filter window radius in coarse pixels (He & Sun 2015)
  double upsample_epsilon = 1e-4;    // guided-filter ε on the normalised guide (He et al. 2013)
  float clamp_min = 0.0f;            // output clamp (a matte lives in [0, 1]); clamped values counted
  float clamp_max = 1.0f;
};

// Defaults for PropagateSparse: shadings are >= 0 but unbounded above (clamp_max = +inf); tolerance
// 1e-6, where the x4 sparse propagation is converged (docs/solvers.md).
MattingOptions PropagationOptions();

struct MatteResult {
  Image alpha;                      // C channels; 0 outside the domain
  int iterations = 0;               // CG iterations (of the coarse system when coarse_factor > 1)
  double relative_residual = 0;     // true ‖b − Aα‖/‖b‖ of the system solved (max over channels)
  bool converged = false;
  size_t clamped = 0;               // pixel-channels moved into [clamp_min, clamp_max]
  size_t unconstrained_pixels = 0;  // domain pixels cut off from every constraint (fallback below)
  std::string message;
};

// Minimises, per channel c, αᵀ L α + λ Σ_{i constrained} (α_i − b_i)²  ⇔  (L + λD) α = λ D b,
// all channels with the same matrix and the same Jacobi preconditioner.
//   guide: 3 channels, linear RGB (see the top of this file); domain: 1 = unknown; constraint_values:
//   C >= 1 channels; constrained: 1 = pixel carries a value (only inside the domain it counts).
//   initial: optional warm start (C channels, same size), used at full resolution only; without it
//   the full-resolution solve starts from the warm_start_factor coarse solve.
//   constraint_weights: optional, 1 channel, finite >= 0: a constrained pixel's λ becomes
//   λ·weight (Levin et al. 2008 §3's soft constraints, (L + Λ) α = Λ b); null: λ everywhere. At a
//   coarse level a block's values are the weight-averaged constraint values and its λ the mean
//   weight over its domain pixels times λ. A constrained pixel of weight 0 is unconstrained.
// Fallbacks: an empty domain returns zeros with converged = true; domain components that no
// constraint reaches get the mean of all constraint values (counted in unconstrained_pixels).
// Errors: size or channel mismatch, no constrained pixel in a non-empty domain, non-finite guide or
// warm start in the domain, non-finite value at a constrained pixel, coarse_factor not 1, 2 or 4,
// warm_start_factor not 0, 2 or 4, constraint weights of the wrong size or negative / non-finite.
MatteResult SolveMatte(const Image& guide, const Mask& domain, const Image& constraint_values,
                       const Mask& constrained, const MattingOptions& options = {},
                       const Image* initial = nullptr, const Image* constraint_weights = nullptr);

// Stage 6's propagation of S_sun, S_sky, S_ind from the sparse vertex pixels: SolveMatte with the
// propagation defaults (no upper clamp).
MatteResult PropagateSparse(const Image& guide, const Mask& domain, const Image& values, const Mask& constrained,
                            const MattingOptions& options = PropagationOptions());

// Guided upsampling (the "fast guided filter", He & Sun 2015, arXiv:1505.00996): per coarse window
// the affine model q = aᵀI + b of the guided filter (He, Sun & Tang, PAMI 2013) is fitted between the
// coarse guide and the coarse values, a and b are box-averaged and bilinearly upsampled, and applied
// to the fine guide. Mask-aware throughout; fine pixel (x, y) lies in coarse pixel (x / f, y / f).
// Values affine in the guide are reproduced (up to ε). Returns C channels at the fine size.
Image GuidedUpsample(const Image& coarse_guide, const Mask& coarse_domain, const Image& coarse_values,
                     const Image& fine_guide, const Mask& fine_domain, int factor, int radius, double epsilon);

}  // namespace sunshift
