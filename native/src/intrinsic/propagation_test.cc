#include "intrinsic/propagation.h"

#include <gtest/gtest.h>

#include <Eigen/SparseCore>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <functional>
#include <limits>
#include <random>

namespace sunshift {
namespace {

// A domain with round holes, a notch from the border, a one-pixel wall with a small door and a
// diagonal one-pixel wall: the cases a geometric coarsening gets wrong first (2x2 blocks straddle
// a diagonal wall, so the coarse levels see a leak there).
Mask HoledDomain(int w, int h, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Mask m(w, h, 1, 1);
  for (int k = 0; k < 8; ++k) {
    const double cx = u(rng) * w, cy = u(rng) * h, r = 2 + u(rng) * 0.08 * w;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        if ((x - cx) * (x - cx) + (y - cy) * (y - cy) < r * r) m.at(x, y) = 0;
  }
  for (int y = 0; y < h / 3; ++y)
    for (int x = w / 2; x < w / 2 + 3; ++x) m.at(x, y) = 0;  // notch from the top border
  for (int y = 0; y < h; ++y)
    if (y < h / 2 || y > h / 2 + 1) m.at(3 * w / 4, y) = 0;  // wall with a 2-pixel door
  for (int y = h / 2; y < h; ++y)
    if (y - h / 2 < w / 4) m.at(y - h / 2, y) = 0;  // diagonal wall from the left border
  return m;
}

// The problem A u = f assembled independently, as a sparse matrix over the domain pixels.
Eigen::SparseMatrix<double> Assemble(const Mask& domain, const Image& diagonal, std::vector<int>* index) {
  const int w = domain.width(), h = domain.height();
  index->assign(static_cast<size_t>(w) * h, -1);
  int n = 0;
  for (int i = 0; i < w * h; ++i)
    if (domain.data()[i]) (*index)[i] = n++;
  std::vector<Eigen::Triplet<double>> t;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int i = (*index)[y * w + x];
      if (i < 0) continue;
      double d = diagonal.at(x, y);
      const int nb[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
      for (const auto& q : nb) {
        if (q[0] < 0 || q[1] < 0 || q[0] >= w || q[1] >= h) continue;
        const int j = (*index)[q[1] * w + q[0]];
        if (j < 0) continue;
        d += 1;
        t.emplace_back(i, j, -1.0);
      }
      t.emplace_back(i, i, d);
    }
  Eigen::SparseMatrix<double> a(n, n);
  a.setFromTriplets(t.begin(), t.end());
  return a;
}

double IndependentResidual(const Mask& domain, const Image& diagonal, const Image& rhs, const Image& u) {
  std::vector<int> index;
  const Eigen::SparseMatrix<double> a = Assemble(domain, diagonal, &index);
  Eigen::VectorXd x(a.rows()), b(a.rows());
  for (size_t p = 0; p < index.size(); ++p)
    if (index[p] >= 0) x[index[p]] = u.data()[p], b[index[p]] = rhs.data()[p];
  return (a * x - b).norm() / b.norm();
}

struct Problem {
  Mask domain;
  Image diagonal, rhs;
};

// Screened Poisson of the S_env refinement kind: w = 0.01 everywhere, +1 at 5 % "pair" pixels.
Problem RandomProblem(int w, int h, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Problem p{HoledDomain(w, h, seed), Image(w, h, 1, 0.01f), Image(w, h, 1)};
  for (int i = 0; i < w * h; ++i) {
    if (rng() % 20 == 0) p.diagonal.data()[i] += 1.0f;
    p.rhs.data()[i] = p.domain.data()[i] ? u(rng) : 0.0f;
  }
  return p;
}

TEST(ScreenedPoisson, MultigridAndCgAgreeOnAHoledDomain) {
  const Problem p = RandomProblem(203, 151, 1);  // odd sizes on purpose
  ScreenedPoissonOptions mg_options, cg_options;
  mg_options.tolerance = cg_options.tolerance = 1e-9;
  cg_options.solver = PoissonSolver::kConjugateGradient;
  const PoissonResult mg = SolveScreenedPoisson(p.domain, p.diagonal, p.rhs, mg_options);
  const PoissonResult cg = SolveScreenedPoisson(p.domain, p.diagonal, p.rhs, cg_options);
  ASSERT_TRUE(mg.converged) << mg.message;
  ASSERT_TRUE(cg.converged) << cg.message;
  EXPECT_FALSE(mg.used_fallback);
  EXPECT_LT(mg.iterations, 16);          // measured 11 (Jacobi CG: 157)
  EXPECT_GT(cg.iterations, 5 * mg.iterations);
  double worst = 0, scale = 0;
  for (int i = 0; i < 203 * 151; ++i) {
    worst = std::max(worst, std::abs(double(mg.solution.data()[i]) - cg.solution.data()[i]));
    scale = std::max(scale, std::abs(double(cg.solution.data()[i])));
  }
  EXPECT_GT(scale, 1.0);
  EXPECT_LT(worst, 1e-5 * scale);  // both within 1e-9 relative residual; float storage
  // The reported residual is the true one.
  EXPECT_NEAR(IndependentResidual(p.domain, p.diagonal, p.rhs, mg.solution), mg.relative_residual, 1e-6);
  EXPECT_LE(mg.relative_residual, 1e-9);
}

TEST(ScreenedPoisson, ReportedResidualAtAModerateTolerance) {
  const Problem p = RandomProblem(97, 64, 2);
  ScreenedPoissonOptions options;
  options.tolerance = 1e-4;
  for (PoissonSolver solver : {PoissonSolver::kMultigrid, PoissonSolver::kConjugateGradient}) {
    options.solver = solver;
    const PoissonResult r = SolveScreenedPoisson(p.domain, p.diagonal, p.rhs, options);
    ASSERT_TRUE(r.converged);
    EXPECT_LE(r.relative_residual, 1e-4);
    EXPECT_NEAR(IndependentResidual(p.domain, p.diagonal, p.rhs, r.solution), r.relative_residual,
                0.01 * r.relative_residual + 1e-7);
  }
}

TEST(ScreenedPoisson, IterationCapFallsBackToCg) {
  const Problem p = RandomProblem(64, 64, 3);
  ScreenedPoissonOptions options;
  options.max_iterations = 1;
  options.tolerance = 1e-10;
  const PoissonResult r = SolveScreenedPoisson(p.domain, p.diagonal, p.rhs, options);
  EXPECT_TRUE(r.used_fallback);
  EXPECT_TRUE(r.converged);
  EXPECT_GT(r.fallback_iterations, 0);
  options.cg_fallback = false;
  const PoissonResult capped = SolveScreenedPoisson(p.domain, p.diagonal, p.rhs, options);
  EXPECT_FALSE(capped.converged);
  EXPECT_EQ(capped.iterations, 1);
  EXPECT_GT(capped.relative_residual, 1e-10);
  EXPECT_NE(capped.message.find("NOT converged"), std::string::npos);
}

TEST(ScreenedPoisson, DegenerateInputs) {
  // Empty domain.
  const PoissonResult empty = SolveScreenedPoisson(Mask(5, 4, 1, 0), Image(5, 4, 1), Image(5, 4, 1, 1.0f));
  EXPECT_TRUE(empty.converged);
  for (float v : empty.solution.values()) EXPECT_EQ(v, 0.0f);
  // 1x1: d u = f.
  const PoissonResult one = SolveScreenedPoisson(Mask(1, 1, 1, 1), Image(1, 1, 1, 4.0f), Image(1, 1, 1, 2.0f));
  EXPECT_TRUE(one.converged);
  EXPECT_NEAR(one.solution.at(0, 0), 0.5f, 1e-7);
  // A component with d = 0 everywhere is singular: u = 0 there, counted.
  Mask domain(10, 6, 1, 1);
  Image diagonal(10, 6, 1, 0.0f), rhs(10, 6, 1, 1.0f);
  for (int y = 0; y < 6; ++y) domain.at(4, y) = 0;
  for (int y = 0; y < 6; ++y)
    for (int x = 5; x < 10; ++x) diagonal.at(x, y) = 0.5f;
  const PoissonResult singular = SolveScreenedPoisson(domain, diagonal, rhs);
  EXPECT_EQ(singular.singular_pixels, 24u);
  EXPECT_EQ(singular.singular.at(0, 0), 1);
  EXPECT_EQ(singular.singular.at(7, 0), 0);
  EXPECT_TRUE(singular.converged);
  for (int y = 0; y < 6; ++y) {
    EXPECT_EQ(singular.solution.at(0, y), 0.0f);
    EXPECT_NEAR(singular.solution.at(7, y), 2.0f, 1e-5);  // (L + 0.5) u = 1 with u constant
  }
  // Bad values.
  Image nan_rhs(10, 6, 1, 1.0f);
  nan_rhs.at(2, 2) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(SolveScreenedPoisson(domain, diagonal, nan_rhs), Error);
  Image negative = diagonal;
  negative.at(6, 1) = -1.0f;
  EXPECT_THROW(SolveScreenedPoisson(domain, negative, rhs), Error);
  EXPECT_THROW(SolveScreenedPoisson(domain, Image(9, 6, 1), rhs), Error);
}

TEST(DiffusionFill, AffineFieldIsFilledExactly) {
  // An affine function of x is discrete-harmonic and satisfies the Neumann borders at top and bottom.
  const int w = 80, h = 50;
  Image values(w, h, 2);
  Mask known(w, h, 1, 1), fill(w, h, 1, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      values.at(x, y, 0) = 0.2f + 0.01f * x;
      values.at(x, y, 1) = 1.0f - 0.005f * x;
      if (x >= 30 && x < 45) known.at(x, y) = 0, fill.at(x, y) = 1;
    }
  Image input = values;
  for (int y = 0; y < h; ++y)
    for (int x = 30; x < 45; ++x) input.at(x, y, 0) = input.at(x, y, 1) = -7.0f;  // garbage in the band
  const DiffusionFillResult r = DiffusionFill(input, known, fill);
  ASSERT_TRUE(r.converged) << r.message;
  EXPECT_EQ(r.isolated_pixels, 0u);
  for (int i = 0; i < w * h * 2; ++i) EXPECT_NEAR(r.values.data()[i], values.data()[i], 1e-5);
}

TEST(DiffusionFill, IsolatedBandGetsTheKnownMeanAndNoKnownIsAnError) {
  // A band island enclosed by pixels that are neither known nor band (Neumann all round).
  const int w = 20, h = 20;
  Image values(w, h, 1);
  Mask known(w, h, 1, 0), fill(w, h, 1, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (x < 5) known.at(x, y) = 1, values.at(x, y) = x < 2 ? 1.0f : 3.0f;  // mean 2.2
      if (x >= 10 && x < 15 && y >= 10 && y < 15) fill.at(x, y) = 1;
    }
  const DiffusionFillResult r = DiffusionFill(values, known, fill);
  EXPECT_EQ(r.isolated_pixels, 25u);
  EXPECT_NEAR(r.values.at(12, 12), 2.2f, 1e-6);
  EXPECT_EQ(r.values.at(3, 3), 3.0f);  // known pixels untouched
  EXPECT_THROW(DiffusionFill(values, Mask(w, h, 1, 0), fill), Error);
  Image nan_values = values;
  nan_values.at(0, 0) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(DiffusionFill(nan_values, known, fill), Error);
}

TEST(EnvRefinement, AllPixelsConstrainedGivesTheConstraints) {
  const int w = 60, h = 40;
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Image env(w, h, 3), offsets(w, h, 3);
  for (float& v : env.values()) v = 0.5f + u(rng);
  for (float& v : offsets.values()) v = 0.4f * u(rng) - 0.2f;
  const Mask all(w, h, 1, 1);
  // A stiff pair term: S^n = S + x up to ‖L x‖ / κ.
  EnvRefinementOptions stiff;
  stiff.constraint_weight = 1e6;
  stiff.solver.tolerance = 1e-10;
  const EnvRefinementResult r = RefineEnvShading(env, all, offsets, all, stiff);
  ASSERT_TRUE(r.converged) << r.message;
  for (int i = 0; i < w * h * 3; ++i) EXPECT_NEAR(r.env_shading.data()[i], env.data()[i] + offsets.data()[i], 1e-5);
  // The thesis weights with a constant offset c: ∇u = 0 is exact, so u = c / (1 + w) analytically.
  Image constant(w, h, 3, 0.1f);
  const EnvRefinementResult c = RefineEnvShading(env, all, constant, all);
  ASSERT_TRUE(c.converged);
  for (int i = 0; i < w * h * 3; ++i) EXPECT_NEAR(c.env_shading.data()[i] - env.data()[i], 0.1 / 1.01, 1e-6);
  // No pairs: S^n = S.
  const EnvRefinementResult none = RefineEnvShading(env, all, offsets, Mask(w, h, 1, 0));
  for (int i = 0; i < w * h * 3; ++i) EXPECT_EQ(none.env_shading.data()[i], env.data()[i]);
}

TEST(EnvRefinement, NegativeValuesAreReconstrainedUntilNoneRemain) {
  // A cavity (S_env ≈ 0.01) next to a shadow boundary whose pairs ask for an offset of −0.3: the
  // smooth propagation of the offset drives the cavity negative; the re-constraint pins it to S_env.
  const int w = 96, h = 64;
  Image env(w, h, 3, 0.5f), offsets(w, h, 3, 0.0f);
  Mask domain = HoledDomain(w, h, 5), constrained(w, h, 1, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double dx = x - 40, dy = y - 32;
      if (dx * dx + dy * dy < 64) {
        domain.at(x, y) = 1;
        for (int c = 0; c < 3; ++c) env.at(x, y, c) = 0.01f * (1 + c);
      }
      if (x == 30 && y > 10 && y < 54) {
        domain.at(x, y) = 1;
        constrained.at(x, y) = 1;
        for (int c = 0; c < 3; ++c) offsets.at(x, y, c) = -0.3f;
      }
    }
  const EnvRefinementResult r = RefineEnvShading(env, domain, offsets, constrained);
  ASSERT_TRUE(r.converged) << r.message;
  EXPECT_GE(r.rounds, 2);
  EXPECT_LE(r.rounds, 4);
  EXPECT_GT(r.reconstrained, 0u);
  EXPECT_EQ(r.remaining_negative, 0u);
  float lowest = 1;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (domain.at(x, y))
        for (int c = 0; c < 3; ++c) lowest = std::min(lowest, r.env_shading.at(x, y, c));
  EXPECT_GE(lowest, 0.0f);
  EXPECT_EQ(r.env_shading.at(40, 32, 0), env.at(40, 32, 0));  // cavity centre: re-constrained to S_env
  EXPECT_LT(r.env_shading.at(30, 32, 0), 0.5f - 0.1f);       // the pairs still pull their side down
  // Without re-constraint rounds the same case goes negative, clamped by the fallback and counted.
  EnvRefinementOptions once;
  once.max_rounds = 1;
  const EnvRefinementResult clamped = RefineEnvShading(env, domain, offsets, constrained, once);
  EXPECT_GT(clamped.remaining_negative, 0u);
  EXPECT_EQ(clamped.reconstrained, 0u);
}

TEST(EnvRefinement, BadInputsAreErrors) {
  Image env(8, 8, 3, 0.5f), offsets(8, 8, 3, 0.0f);
  const Mask all(8, 8, 1, 1);
  Image negative = env;
  negative.at(2, 2, 1) = -0.1f;
  EXPECT_THROW(RefineEnvShading(negative, all, offsets, all), Error);
  Image nan_offsets = offsets;
  nan_offsets.at(1, 1, 0) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(RefineEnvShading(env, all, nan_offsets, all), Error);
  EXPECT_NO_THROW(RefineEnvShading(env, all, nan_offsets, Mask(8, 8, 1, 0)));  // only pairs are read
  EXPECT_THROW(RefineEnvShading(env, all, Image(8, 8, 1), all), Error);
  const EnvRefinementResult empty = RefineEnvShading(env, Mask(8, 8, 1, 0), offsets, all);
  EXPECT_EQ(empty.env_shading.values(), env.values());
}

// ---- Speed (docs/solvers.md). Not a test: run with
//   ./build/native/sunshift_tests --gtest_also_run_disabled_tests --gtest_filter='PoissonBench.*'
// Minimum wall time over `repeat` runs; *cpu gets the minimum process CPU time (all threads), the
// steadier number on a shared machine.
double Seconds(const std::function<void()>& run, int repeat, double* cpu = nullptr) {
  double best = 1e30, best_cpu = 1e30;
  for (int i = 0; i < repeat; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::clock_t c0 = std::clock();
    run();
    best_cpu = std::min(best_cpu, double(std::clock() - c0) / CLOCKS_PER_SEC);
    best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  if (cpu) *cpu = best_cpu;
  return best;
}

void RunPoissonBench(int w, int h, int repeat) {
  // The S_env refinement system: holed domain, w = 0.01, pairs (+1) along a curved boundary.
  Problem p{HoledDomain(w, h, 7), Image(w, h, 1, 0.01f), Image(w, h, 1, 0.0f)};
  Mask band(w, h, 1, 0), known(w, h, 1, 1);
  Image shading(w, h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double edge = 0.5 * h + 0.15 * h * std::sin(2 * M_PI * 1.5 * x / w);
      if (std::abs(y - edge) < 0.75 && p.domain.at(x, y)) {
        p.diagonal.at(x, y) += 1.0f;
        p.rhs.at(x, y) = static_cast<float>(0.05 * std::sin(0.05 * x));
      }
      shading.at(x, y) = static_cast<float>(0.3 + 0.1 * std::sin(6.0 * x / w) * std::cos(4.0 * y / h));
      if (std::abs(y - edge) < 5.0 * w / 320.0) band.at(x, y) = 1, known.at(x, y) = 0;
    }
  printf("\n%dx%d screened Poisson (w = 0.01, pairs along a curve, holed domain)\n", w, h);
  printf("  %-34s %9s %8s %6s %12s\n", "solver", "wall [s]", "cpu [s]", "iters", "residual");
  for (double tolerance : {1e-4, 1e-6}) {
    for (PoissonSolver solver : {PoissonSolver::kMultigrid, PoissonSolver::kConjugateGradient}) {
      ScreenedPoissonOptions options;
      options.solver = solver;
      options.tolerance = tolerance;
      options.cg_fallback = false;
      PoissonResult r;
      double cpu = 0;
      const double t = Seconds([&] { r = SolveScreenedPoisson(p.domain, p.diagonal, p.rhs, options); }, repeat, &cpu);
      printf("  %-34s %9.3f %8.3f %6d %12.2e%s\n",
             Format(solver == PoissonSolver::kMultigrid ? "multigrid-CG V(2,2), tol " : "Jacobi CG, tol ", tolerance).c_str(),
             t, cpu, r.iterations, r.relative_residual, r.converged ? "" : " NOT converged");
    }
  }
  DiffusionFillResult fill;
  double cpu = 0;
  const double t = Seconds([&] { fill = DiffusionFill(shading, known, band); }, repeat, &cpu);
  size_t band_pixels = 0;
  for (uint8_t b : band.values()) band_pixels += b;
  double worst = 0;
  for (int i = 0; i < w * h; ++i)
    if (band.data()[i]) worst = std::max(worst, std::abs(double(fill.values.data()[i]) - shading.data()[i]));
  printf("  diffusion fill of a %zu-pixel band (multigrid, 1e-6): %.3f s wall, %.3f s cpu, %d iterations, "
         "residual %.2e, max |fill - smooth truth| %.2e\n", band_pixels, t, cpu, fill.iterations, fill.relative_residual,
         worst);
}

TEST(PoissonBench, DISABLED_Speed) {
  RunPoissonBench(320, 240, 5);
  RunPoissonBench(1155, 866, 3);
}

}  // namespace
}  // namespace sunshift
