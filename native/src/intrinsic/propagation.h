// Screened Poisson propagation on a masked pixel grid, for stage 6 (the colour diffusion that fills
// the band along shadow boundaries, thesis §3.4.2) and stage 7 (the S_env refinement of thesis
// §3.5.2 with its negative-value re-constraint; DESIGN.md stages 6 and 7).
//
// The operator, over the unknown pixels of a mask:
//   (A u)_i = Σ_{j ∈ N₄(i) ∩ unknowns} (u_i − u_j) + d_i u_i
// i.e. the 5-point graph Laplacian of the 4-neighbour edges between unknowns (Neumann at mask and
// image borders: no edge leaves the mask) plus a non-negative diagonal d. Dirichlet neighbours
// (known pixels) enter as +1 on d and their value on the right-hand side.
// Solver: geometric multigrid (cell-centred 2:1 coarsening of the mask, red-black Gauss-Seidel,
// bilinear prolongation P renormalised over valid coarse pixels, restriction Pᵀ/4, coarse operator
// ¼·L_c + Pᵀd/4, exact LDLᵀ on the coarsest level) used as the preconditioner of CG; Jacobi-CG as the
// fallback and the cross-check. Measurements and the choice: docs/solvers.md.
#pragma once

#include <string>

#include "core/image.h"

namespace sunshift {

enum class PoissonSolver {
  kMultigrid,          // CG preconditioned by one symmetric V(ν, ν) cycle per iteration
  kConjugateGradient,  // CG preconditioned by the diagonal
};

struct ScreenedPoissonOptions {
  PoissonSolver solver = PoissonSolver::kMultigrid;
  double tolerance = 1e-6;        // on the true ‖f − A u‖₂ / ‖f‖₂, per channel
  int max_iterations = 100;       // multigrid-preconditioned CG iterations (one V-cycle each)
  int cg_max_iterations = 20000;  // Jacobi-CG iterations (as the solver, or as the fallback)
  int smoothing = 2;              // red-black Gauss-Seidel sweeps before and after the coarse correction
  bool cg_fallback = true;        // multigrid not converged: continue with Jacobi-CG from its result
};

struct PoissonResult {
  Image solution;                // C channels; 0 outside the unknowns
  int iterations = 0;            // multigrid (or CG) iterations, summed over channels
  int fallback_iterations = 0;   // Jacobi-CG iterations spent after multigrid, summed over channels
  double relative_residual = 0;  // max over channels of the true ‖f − A u‖ / ‖f‖
  bool converged = false;
  bool used_fallback = false;
  size_t singular_pixels = 0;    // unknowns in components with d = 0 everywhere (A singular): set to 0
  Mask singular;                 // 1 on those pixels
  std::string message;
};

// Solves A u = f over the pixels with domain = 1. diagonal: 1 channel, d >= 0 and finite on the
// domain; rhs: C channels, finite on the domain (same operator for every channel). initial: optional
// warm start, C channels. Components of the domain where d = 0 everywhere are singular (constants
// are in the null space): documented fallback u = 0 there, counted in singular_pixels.
PoissonResult SolveScreenedPoisson(const Mask& domain, const Image& diagonal, const Image& rhs,
                                   const ScreenedPoissonOptions& options = {}, const Image* initial = nullptr);

// ---- Stage 6: colour diffusion into a band ----
struct DiffusionFillResult {
  Image values;                  // the input with the band pixels replaced
  int iterations = 0;
  double relative_residual = 0;
  bool converged = false;
  size_t isolated_pixels = 0;    // band pixels with no known pixel in their component: set to the mean
  std::string message;
};

// Harmonic fill: the pixels with fill = 1 and known = 0 become unknowns of Δu = 0, with Dirichlet
// values from their known 4-neighbours and Neumann borders elsewhere (neither known nor fill, image
// border). Band components with no known neighbour get the per-channel mean of all known pixels.
// Errors: sizes, non-finite known values, a band but no known pixel.
DiffusionFillResult DiffusionFill(const Image& values, const Mask& known, const Mask& fill,
                                  const ScreenedPoissonOptions& options = {});

// ---- Stage 7: S_env refinement, thesis §3.5.2 ----
struct EnvRefinementOptions {
  double screen_weight = 0.01;     // w: keep S_env^n close to S_env away from the pairs (thesis §3.5.2)
  double constraint_weight = 1.0;  // weight of the pair term Σ_∂S (the thesis weighs it as the others)
  int max_rounds = 10;             // solves per channel, the first one included (thesis: 2 sufficed)
  ScreenedPoissonOptions solver;
};

struct EnvRefinementResult {
  Image env_shading;               // S_env^n, C channels; S_env outside the domain
  int rounds = 0;                  // the most solves any channel needed
  size_t reconstrained = 0;        // pixel-channels fixed to S_env^n = S_env because they went negative
  size_t remaining_negative = 0;   // negative after max_rounds: clamped to 0 (fallback)
  int iterations = 0;              // solver iterations over all channels and rounds
  double relative_residual = 0;    // worst over all solves
  bool converged = false;
  std::string message;
};

// argmin over S^n of  κ Σ_{∂S} (S + x − S^n)² + Σ_P ‖∇S − ∇S^n‖² + w Σ_P (S − S^n)²  per channel, solved
// for the offset u = S^n − S:  (L + w + κ·1_∂S) u = κ·1_∂S·x,  P = the domain, ∂S = constrained ∩ P.
// Then, while any S^n < 0: those pixel-channels get the hard constraint u = 0 (x_sl = 0, S^n = S)
// in place of their pair constraint, and the channel is solved again.
//   env_shading: C channels, finite and >= 0 on the domain; offsets: x_sl, C channels, finite on ∂S.
EnvRefinementResult RefineEnvShading(const Image& env_shading, const Mask& domain, const Image& offsets,
                                     const Mask& constrained, const EnvRefinementOptions& options = {});

}  // namespace sunshift
