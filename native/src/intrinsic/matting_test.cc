#include "intrinsic/matting.h"

#include <gtest/gtest.h>

#include <Eigen/IterativeLinearSolvers>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <functional>
#include <limits>
#include <random>

#include "core/color.h"

namespace sunshift {
namespace {

// Two flat colours blended by a linear ramp in x: the colour-line model holds exactly.
struct Blend {
  Image guide, truth;
  Mask domain, constrained;
};

Blend TwoColourBlend(int w, int h) {
  const float f[3] = {0.8f, 0.35f, 0.1f}, b[3] = {0.1f, 0.2f, 0.6f};
  Blend s{Image(w, h, 3), Image(w, h, 1), Mask(w, h, 1, 1), Mask(w, h, 1, 0)};
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      // The ramp edge moves with y so the windows see two-dimensional structure.
      const float a = std::clamp((x - 0.3f * w - 0.1f * y) / (0.25f * w), 0.0f, 1.0f);
      s.truth.at(x, y) = a;
      for (int c = 0; c < 3; ++c) s.guide.at(x, y, c) = a * f[c] + (1 - a) * b[c];
      s.constrained.at(x, y) = (a == 0.0f || a == 1.0f);
    }
  return s;
}

// A shadowed textured image: tiles of random albedo with fine texture, a sun shadow with a
// curved penumbra of varying width, and a hole in the domain (think: sky, unreconstructed).
struct Shadowed {
  Image image, visibility;  // linear RGB; ground-truth v
  Mask domain, constrained;  // tri-map: constrained = outside the penumbra band
  Image labels;              // 0 / 1 on constrained pixels
};

Shadowed ShadowedScene(int w, int h, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  const double px = w / 320.0;  // features scale with the image
  const int cell = std::max(4, static_cast<int>(24 * px));
  const int gx = w / cell + 2, gy = h / cell + 2;
  std::vector<float> site_x(gx * gy), site_y(gx * gy), albedo(3 * gx * gy);
  for (int i = 0; i < gx * gy; ++i) {
    site_x[i] = (i % gx + u(rng)) * cell;
    site_y[i] = (i / gx + u(rng)) * cell;
    for (int c = 0; c < 3; ++c) albedo[3 * i + c] = 0.1f + 0.8f * u(rng);
  }
  const float sun[3] = {3.0f, 2.7f, 2.2f}, env[3] = {0.25f, 0.3f, 0.42f};
  Shadowed s{Image(w, h, 3), Image(w, h, 1), Mask(w, h, 1, 1), Mask(w, h, 1, 0), Image(w, h, 1)};
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      // Albedo: nearest jittered site (Voronoi tiles) times a fine texture.
      const int cx = x / cell, cy = y / cell;
      int best = 0;
      float best_d = 1e30f;
      for (int j = std::max(0, cy - 1); j <= std::min(gy - 1, cy + 1); ++j)
        for (int i = std::max(0, cx - 1); i <= std::min(gx - 1, cx + 1); ++i) {
          const float dx = x - site_x[j * gx + i], dy = y - site_y[j * gx + i];
          if (dx * dx + dy * dy < best_d) best_d = dx * dx + dy * dy, best = j * gx + i;
        }
      const float texture = 0.85f + 0.15f * std::sin(0.9f * x / px) * std::sin(0.7f * y / px + 0.3f * x / px);
      // Shadow: below a curved edge, penumbra width 3..9 px (at 320 px wide) growing with x.
      const double edge = 0.5 * h + 0.15 * h * std::sin(2 * M_PI * 1.5 * x / w);
      const double slope = 0.15 * h * 2 * M_PI * 1.5 / w * std::cos(2 * M_PI * 1.5 * x / w);
      const double dist = (y - edge) / std::sqrt(1 + slope * slope);
      const double width = (3.0 + 6.0 * x / w) * px;
      const double t = std::clamp(0.5 - dist / width, 0.0, 1.0);
      float v = static_cast<float>(t * t * (3 - 2 * t));
      // A pole's shadow across the lit part: core 8 px, 2-px penumbra ramps (at 320 px wide).
      const double pole = (x - 0.35 * w - 0.5 * (y - 0.1 * h)) / std::sqrt(1.25);
      const double tp = std::clamp((std::abs(pole) - 4.0 * px) / (2.0 * px) + 0.5, 0.0, 1.0);
      v = std::min(v, static_cast<float>(tp * tp * (3 - 2 * tp)));
      s.visibility.at(x, y) = v;
      for (int c = 0; c < 3; ++c) s.image.at(x, y, c) = albedo[3 * best + c] * texture * (v * sun[c] + env[c]);
      // Tri-map from the binary labels: a band of half-width (penumbra / 2 + 2 px) along every boundary.
      const bool band = std::abs(dist) < 0.5 * width + 2.0 * px ||
                        (dist < 0 && std::abs(std::abs(pole) - 4.0 * px) < 3.0 * px);
      s.constrained.at(x, y) = !band;
      s.labels.at(x, y) = (dist < 0 && std::abs(pole) >= 4.0 * px) ? 1.0f : 0.0f;
      const double hx = x - 0.8 * w, hy = y - 0.2 * h;
      if (hx * hx + hy * hy < 0.01 * w * w) s.domain.at(x, y) = 0;
    }
  return s;
}

double MaxAbsDiff(const Image& a, const Image& b, const Mask& where) {
  double worst = 0;
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x)
      if (where.at(x, y))
        for (int c = 0; c < a.channels(); ++c) worst = std::max(worst, std::abs(double(a.at(x, y, c)) - b.at(x, y, c)));
  return worst;
}

// The full-resolution system (the defaults solve at 1/4 resolution).
MattingOptions FullResolution(MattingOptions options = {}) {
  options.coarse_factor = 1;
  return options;
}

bool AllFinite(const Image& image) {
  for (float v : image.values())
    if (!std::isfinite(v)) return false;
  return true;
}

TEST(Matting, LaplacianIsSymmetricWithZeroRowSums) {
  const Shadowed s = ShadowedScene(40, 30, 1);
  const MattingLaplacian lap = BuildMattingLaplacian(s.image, s.domain, 1e-5);
  const Eigen::SparseMatrix<double> l = lap.matrix;
  EXPECT_EQ(l.rows(), static_cast<long>(lap.pixel_of_unknown.size()));
  const Eigen::SparseMatrix<double> asym = l - Eigen::SparseMatrix<double>(l.transpose());
  EXPECT_LT(asym.norm(), 1e-9 * l.norm());
  const Eigen::VectorXd row_sums = l * Eigen::VectorXd::Ones(l.rows());
  EXPECT_LT(row_sums.cwiseAbs().maxCoeff(), 1e-9);
  // At most 25 couplings per pixel (pixels within ±2 share a 3x3 window); none outside the domain.
  for (int i = 0; i < l.rows(); ++i) EXPECT_LE(lap.matrix.outerIndexPtr()[i + 1] - lap.matrix.outerIndexPtr()[i], 25);
  int outside = 0;
  for (uint8_t m : s.domain.values()) outside += m == 0;
  EXPECT_GT(outside, 0);
  EXPECT_EQ(l.rows() + outside, 40 * 30);
  EXPECT_GT(lap.guide_scale, 0.5);  // 99th percentile of max(R, G, B) of a sunlit image
}

TEST(Matting, ReproducesALinearBlendOfTwoColours) {
  const Blend s = TwoColourBlend(64, 48);
  MattingOptions options = FullResolution();
  options.tolerance = 1e-9;
  // The blend is affine in the colour, so only the ε‖a‖² regulariser keeps the solution from it:
  // the error is proportional to ε (measured: 8e-3, 1.2e-3, 1.3e-4, 1.3e-5 for ε = 1e-4 ... 1e-7).
  options.epsilon = 1e-6;
  const MatteResult r = SolveMatte(s.guide, s.domain, s.truth, s.constrained, options);
  EXPECT_TRUE(r.converged) << r.message;
  EXPECT_LE(r.relative_residual, 1e-9);
  Mask band(64, 48, 1, 0);
  for (size_t i = 0; i < band.values().size(); ++i) band.values()[i] = !s.constrained.values()[i];
  EXPECT_LT(MaxAbsDiff(r.alpha, s.truth, band), 1e-3);
  EXPECT_LT(MaxAbsDiff(r.alpha, s.truth, s.domain), 1e-3);
  options.epsilon = 1e-7;
  EXPECT_LT(MaxAbsDiff(SolveMatte(s.guide, s.domain, s.truth, s.constrained, options).alpha, s.truth, band), 1e-4);
  options.epsilon = 1e-5;  // the default: a bias of 1.2e-3 on this case
  EXPECT_LT(MaxAbsDiff(SolveMatte(s.guide, s.domain, s.truth, s.constrained, options).alpha, s.truth, band), 2e-3);
}

TEST(Matting, ConstantsPropagateExactly) {
  // L·1 = 0 for any guide: a constant constraint is reproduced everywhere, in every channel.
  const Shadowed textured = ShadowedScene(50, 40, 2);
  Image flat(50, 40, 3);
  for (int i = 0; i < 50 * 40; ++i) flat.data()[3 * i] = 0.4f, flat.data()[3 * i + 1] = 0.5f, flat.data()[3 * i + 2] = 0.6f;
  Image values(50, 40, 3);
  Mask constrained(50, 40, 1, 0);
  std::mt19937 rng(3);
  for (int i = 0; i < 50 * 40; ++i) {
    values.data()[3 * i] = 0.3f, values.data()[3 * i + 1] = 0.7f, values.data()[3 * i + 2] = 1.4f;
    constrained.data()[i] = rng() % 50 == 0;
  }
  MattingOptions options = FullResolution(PropagationOptions());
  // The textured guide makes the system ill-conditioned (L nearly annihilates every α affine in the
  // colour of a window): at a relative residual of 1e-10 the constants are still off by 1.6e-6
  // (1414 CG iterations); at the default 1e-6, by 3e-5.
  options.tolerance = 1e-10;
  for (const Image* guide : {static_cast<const Image*>(&flat), &textured.image}) {
    const MatteResult r = PropagateSparse(*guide, textured.domain, values, constrained, options);
    EXPECT_TRUE(r.converged) << r.message;
    EXPECT_EQ(r.clamped, 0u);
    for (int y = 0; y < 40; ++y)
      for (int x = 0; x < 50; ++x) {
        if (!textured.domain.at(x, y)) {
          EXPECT_EQ(r.alpha.at(x, y, 0), 0.0f);  // outside the domain: 0
          continue;
        }
        EXPECT_NEAR(r.alpha.at(x, y, 0), 0.3, 5e-6);
        EXPECT_NEAR(r.alpha.at(x, y, 1), 0.7, 5e-6);
        EXPECT_NEAR(r.alpha.at(x, y, 2), 1.4, 5e-6);
      }
  }
}

// The system (L + λD) α = λ D b, rebuilt from the public Laplacian.
struct System {
  Eigen::SparseMatrix<double> a;
  Eigen::MatrixXd b;
  MattingLaplacian lap;
};

System BuildSystem(const Image& guide, const Mask& domain, const Image& values, const Mask& constrained,
                   double lambda) {
  System s{{}, {}, BuildMattingLaplacian(guide, domain, 1e-5)};
  const int n = static_cast<int>(s.lap.pixel_of_unknown.size()), nc = values.channels();
  Eigen::SparseMatrix<double> d(n, n);
  s.b = Eigen::MatrixXd::Zero(n, nc);
  for (int u = 0; u < n; ++u) {
    const int p = s.lap.pixel_of_unknown[u];
    if (!constrained.data()[p]) continue;
    d.insert(u, u) = lambda;
    for (int c = 0; c < nc; ++c) s.b(u, c) = lambda * values.data()[p * nc + c];
  }
  s.a = Eigen::SparseMatrix<double>(s.lap.matrix) + d;
  return s;
}

TEST(Matting, ReportedResidualMatchesAnIndependentOne) {
  const Shadowed s = ShadowedScene(60, 45, 4);
  MattingOptions options = FullResolution();
  options.tolerance = 1e-5;
  options.clamp_min = -1e9f, options.clamp_max = 1e9f;  // the residual of the unclamped solution
  const MatteResult r = SolveMatte(s.image, s.domain, s.labels, s.constrained, options);
  ASSERT_TRUE(r.converged) << r.message;
  EXPECT_EQ(r.clamped, 0u);
  const System sys = BuildSystem(s.image, s.domain, s.labels, s.constrained, options.constraint_weight);
  Eigen::VectorXd alpha(sys.a.rows());
  for (int u = 0; u < alpha.size(); ++u) alpha[u] = r.alpha.data()[sys.lap.pixel_of_unknown[u]];
  const double independent = (sys.a * alpha - sys.b.col(0)).norm() / sys.b.col(0).norm();
  EXPECT_LE(r.relative_residual, 1e-5);
  EXPECT_NEAR(independent, r.relative_residual, 0.05 * r.relative_residual + 2e-7);  // float storage of α
}

TEST(Matting, AgreesWithEigenConjugateGradient) {
  const Shadowed s = ShadowedScene(60, 45, 5);
  MattingOptions options = FullResolution();
  options.tolerance = 1e-10;
  const MatteResult r = SolveMatte(s.image, s.domain, s.labels, s.constrained, options);
  ASSERT_TRUE(r.converged) << r.message;
  const System sys = BuildSystem(s.image, s.domain, s.labels, s.constrained, options.constraint_weight);
  Eigen::ConjugateGradient<Eigen::SparseMatrix<double>, Eigen::Lower | Eigen::Upper> cg(sys.a);
  cg.setTolerance(1e-12);
  cg.setMaxIterations(100000);
  const Eigen::VectorXd reference = cg.solve(sys.b.col(0));
  ASSERT_EQ(cg.info(), Eigen::Success);
  double worst = 0;
  for (int u = 0; u < reference.size(); ++u)
    worst = std::max(worst, std::abs(std::clamp(reference[u], 0.0, 1.0) - r.alpha.data()[sys.lap.pixel_of_unknown[u]]));
  EXPECT_LT(worst, 1e-5);
}

// Per-pixel constraint weights (soft constraints, Levin et al. 2008 §3): (L + λW) α = λ W b.
TEST(Matting, PerPixelWeightsSolveTheWeightedSystem) {
  const Shadowed s = ShadowedScene(60, 45, 8);
  // Soft constraints toward the truth inside the band, at 1 % of the hard λ.
  Mask constrained = s.constrained;
  Image values = s.labels, weights(60, 45, 1, 1.0f);
  for (int i = 0; i < 60 * 45; ++i)
    if (!s.constrained.data()[i]) constrained.data()[i] = 1, values.data()[i] = s.visibility.data()[i], weights.data()[i] = 0.01f;
  MattingOptions options = FullResolution();
  options.tolerance = 1e-10;
  const MatteResult r = SolveMatte(s.image, s.domain, values, constrained, options, nullptr, &weights);
  ASSERT_TRUE(r.converged) << r.message;
  System sys = BuildSystem(s.image, s.domain, values, constrained, options.constraint_weight);
  for (int u = 0; u < sys.a.rows(); ++u) {  // rescale the diagonal and the right-hand side by the weights
    const int p = sys.lap.pixel_of_unknown[u];
    sys.a.coeffRef(u, u) -= options.constraint_weight * (1.0 - weights.data()[p]);
    sys.b(u, 0) *= weights.data()[p];
  }
  Eigen::ConjugateGradient<Eigen::SparseMatrix<double>, Eigen::Lower | Eigen::Upper> cg(sys.a);
  cg.setTolerance(1e-12);
  cg.setMaxIterations(100000);
  const Eigen::VectorXd reference = cg.solve(sys.b.col(0));
  ASSERT_EQ(cg.info(), Eigen::Success);
  double worst = 0, band_error_soft = 0, band_error_hard = 0;
  const MatteResult hard = SolveMatte(s.image, s.domain, s.labels, s.constrained, options);
  for (int u = 0; u < reference.size(); ++u) {
    const int p = sys.lap.pixel_of_unknown[u];
    worst = std::max(worst, std::abs(std::clamp(reference[u], 0.0, 1.0) - r.alpha.data()[p]));
    if (s.constrained.data()[p]) continue;
    band_error_soft += std::abs(r.alpha.data()[p] - s.visibility.data()[p]);
    band_error_hard += std::abs(hard.alpha.data()[p] - s.visibility.data()[p]);
  }
  EXPECT_LT(worst, 1e-5);
  EXPECT_LT(band_error_soft, band_error_hard);  // the soft term pulls the band toward its values
}

// All-ones weights are no weights, bit for bit, at full resolution and coarse; zero weight is no
// constraint; bad weights throw.
TEST(Matting, UnitWeightsAreTheUnweightedSolveAndBadWeightsThrow) {
  const Shadowed s = ShadowedScene(48, 36, 9);
  const Image ones(48, 36, 1, 1.0f);
  for (int f : {1, 2, 4}) {
    MattingOptions options;
    options.coarse_factor = f;
    const MatteResult plain = SolveMatte(s.image, s.domain, s.labels, s.constrained, options);
    const MatteResult weighted = SolveMatte(s.image, s.domain, s.labels, s.constrained, options, nullptr, &ones);
    EXPECT_EQ(plain.alpha.values(), weighted.alpha.values()) << f;
    EXPECT_EQ(plain.iterations, weighted.iterations) << f;
  }
  Image zero_right = ones;
  Mask fewer = s.constrained;
  for (int y = 0; y < 36; ++y)
    for (int x = 24; x < 48; ++x) zero_right.at(x, y) = 0.0f, fewer.at(x, y) = 0;
  MattingOptions options = FullResolution();
  EXPECT_EQ(SolveMatte(s.image, s.domain, s.labels, fewer, options).alpha.values(),
            SolveMatte(s.image, s.domain, s.labels, s.constrained, options, nullptr, &zero_right).alpha.values());
  Image bad = ones;
  bad.at(3, 3) = -1.0f;
  EXPECT_THROW(SolveMatte(s.image, s.domain, s.labels, s.constrained, options, nullptr, &bad), Error);
  bad.at(3, 3) = std::nanf("");
  EXPECT_THROW(SolveMatte(s.image, s.domain, s.labels, s.constrained, options, nullptr, &bad), Error);
  const Image wrong_size(4, 4, 1, 1.0f);
  EXPECT_THROW(SolveMatte(s.image, s.domain, s.labels, s.constrained, options, nullptr, &wrong_size), Error);
}

TEST(Matting, ChannelsShareTheMatrixAndMatchSeparateSolves) {
  const Shadowed s = ShadowedScene(48, 36, 6);
  Image values(48, 36, 3);
  for (int y = 0; y < 36; ++y)
    for (int x = 0; x < 48; ++x) {
      values.at(x, y, 0) = s.labels.at(x, y);
      values.at(x, y, 1) = 0.2f + 0.01f * x;
      values.at(x, y, 2) = 1.0f - s.labels.at(x, y);
    }
  MattingOptions options = FullResolution();
  options.tolerance = 1e-9;
  const MatteResult together = SolveMatte(s.image, s.domain, values, s.constrained, options);
  ASSERT_TRUE(together.converged);
  for (int c = 0; c < 3; ++c) {
    Image one(48, 36, 1);
    for (int i = 0; i < 48 * 36; ++i) one.data()[i] = values.data()[3 * i + c];
    const MatteResult alone = SolveMatte(s.image, s.domain, one, s.constrained, options);
    for (int i = 0; i < 48 * 36; ++i) EXPECT_NEAR(together.alpha.data()[3 * i + c], alone.alpha.data()[i], 1e-6);
  }
}

TEST(Matting, WarmStartFromTheSolutionNeedsNoIterations) {
  const Shadowed s = ShadowedScene(48, 36, 7);
  MattingOptions options = FullResolution();
  options.clamp_min = -1e9f, options.clamp_max = 1e9f;
  options.warm_start_factor = 0;
  const MatteResult cold = SolveMatte(s.image, s.domain, s.labels, s.constrained, options);
  ASSERT_TRUE(cold.converged);
  EXPECT_GT(cold.iterations, 10);
  const MatteResult warm = SolveMatte(s.image, s.domain, s.labels, s.constrained, options, &cold.alpha);
  EXPECT_TRUE(warm.converged);
  EXPECT_LE(warm.iterations, 2);
}

TEST(Matting, ClampsToTheUnitIntervalAndCounts) {
  const Blend s = TwoColourBlend(40, 30);
  Image values = s.truth;
  for (float& v : values.values()) v = 2.0f * v - 0.5f;  // constraints at -0.5 and 1.5
  for (int f : {1, 4}) {
    MattingOptions options;
    options.coarse_factor = f;
    const MatteResult r = SolveMatte(s.guide, s.domain, values, s.constrained, options);
    EXPECT_GT(r.clamped, 0u);
    float lo = 1, hi = 0;
    for (float v : r.alpha.values()) lo = std::min(lo, v), hi = std::max(hi, v);
    EXPECT_EQ(lo, 0.0f);
    EXPECT_EQ(hi, 1.0f);
  }
  // Propagation of shadings: only the lower bound.
  const MatteResult p = PropagateSparse(s.guide, s.domain, values, s.constrained, FullResolution(PropagationOptions()));
  float hi_p = 0;
  for (float v : p.alpha.values()) hi_p = std::max(hi_p, v);
  EXPECT_NEAR(hi_p, 1.5f, 1e-4);
}

TEST(Matting, UnconstrainedComponentGetsTheMeanConstraint) {
  // Two domain halves separated by a 3-pixel wide gap (3x3 windows cannot bridge it); only the left
  // half carries constraints (0.2 and 0.6 in equal numbers).
  const Shadowed s = ShadowedScene(30, 20, 8);
  Mask domain(30, 20, 1, 1), constrained(30, 20, 1, 0);
  Image values(30, 20, 1);
  for (int y = 0; y < 20; ++y)
    for (int x = 0; x < 30; ++x) {
      if (x >= 14 && x < 17) domain.at(x, y) = 0;
      if (x < 2) constrained.at(x, y) = 1, values.at(x, y) = x == 0 ? 0.2f : 0.6f;
    }
  // At full resolution: a coarse solve bridges gaps narrower than its factor.
  const MatteResult r = PropagateSparse(s.image, domain, values, constrained, FullResolution(PropagationOptions()));
  EXPECT_EQ(r.unconstrained_pixels, 13u * 20u);
  for (int y = 0; y < 20; ++y)
    for (int x = 17; x < 30; ++x) EXPECT_NEAR(r.alpha.at(x, y), 0.4f, 1e-6);
  EXPECT_TRUE(r.converged) << r.message;
}

TEST(Matting, DegenerateInputs) {
  const Shadowed s = ShadowedScene(20, 16, 9);
  for (int f : {1, 2, 4}) {
    MattingOptions o;
    o.coarse_factor = f;
    // Empty domain: nothing to solve, zeros.
    const MatteResult empty = SolveMatte(s.image, Mask(20, 16, 1, 0), s.labels, s.constrained, o);
    EXPECT_TRUE(empty.converged);
    EXPECT_EQ(empty.alpha.width(), 20);
    for (float v : empty.alpha.values()) EXPECT_EQ(v, 0.0f);
    // No constraint: an error, not a silent constant.
    EXPECT_THROW(SolveMatte(s.image, s.domain, s.labels, Mask(20, 16, 1, 0), o), Error);
    // 1x1: the constrained value; unconstrained: an error.
    const Image one(1, 1, 3, 0.5f);
    const MatteResult single = SolveMatte(one, Mask(1, 1, 1, 1), Image(1, 1, 1, 0.25f), Mask(1, 1, 1, 1), o);
    EXPECT_TRUE(single.converged);
    EXPECT_NEAR(single.alpha.at(0, 0), 0.25f, 1e-6);
    EXPECT_THROW(SolveMatte(one, Mask(1, 1, 1, 1), Image(1, 1, 1, 0.25f), Mask(1, 1, 1, 0), o), Error);
    // NaN in the guide inside the domain: an error naming the pixel; outside the domain: ignored.
    Image nan_guide = s.image;
    nan_guide.at(3, 4, 1) = std::numeric_limits<float>::quiet_NaN();
    EXPECT_THROW(SolveMatte(nan_guide, s.domain, s.labels, s.constrained, o), Error);
    Mask domain = s.domain;
    domain.at(3, 4) = 0;
    const MatteResult masked = SolveMatte(nan_guide, domain, s.labels, s.constrained, o);
    EXPECT_TRUE(AllFinite(masked.alpha));
    EXPECT_TRUE(masked.converged) << masked.message;
    // NaN values count only where constrained.
    Image nan_values = s.labels;
    nan_values.at(5, 5) = std::numeric_limits<float>::quiet_NaN();
    Mask constrained = s.constrained;
    constrained.at(5, 5) = 1;
    EXPECT_THROW(SolveMatte(s.image, s.domain, nan_values, constrained, o), Error);
    constrained.at(5, 5) = 0;
    EXPECT_TRUE(AllFinite(SolveMatte(s.image, s.domain, nan_values, constrained, o).alpha));
    // Shapes.
    EXPECT_THROW(SolveMatte(Image(20, 16, 1), s.domain, s.labels, s.constrained, o), Error);
    EXPECT_THROW(SolveMatte(s.image, Mask(19, 16, 1, 1), s.labels, s.constrained, o), Error);
    // A black guide (all colours equal) still works: pure smoothing.
    const MatteResult black = SolveMatte(Image(20, 16, 3), s.domain, s.labels, s.constrained, o);
    EXPECT_TRUE(black.converged);
    EXPECT_TRUE(AllFinite(black.alpha));
  }
  MattingOptions bad;
  bad.coarse_factor = 3;
  EXPECT_THROW(SolveMatte(s.image, s.domain, s.labels, s.constrained, bad), Error);
  bad = MattingOptions();
  bad.warm_start_factor = 8;
  EXPECT_THROW(SolveMatte(s.image, s.domain, s.labels, s.constrained, bad), Error);
}

TEST(Matting, IterationCapIsReported) {
  const Shadowed s = ShadowedScene(48, 36, 10);
  MattingOptions options = FullResolution();
  options.max_iterations = 3;
  const MatteResult r = SolveMatte(s.image, s.domain, s.labels, s.constrained, options);
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.iterations, 3);
  EXPECT_GT(r.relative_residual, options.tolerance);
  EXPECT_NE(r.message.find("NOT converged"), std::string::npos);
  EXPECT_TRUE(AllFinite(r.alpha));
}

TEST(Matting, GuidedUpsamplingReproducesValuesAffineInTheGuide) {
  const Shadowed s = ShadowedScene(64, 48, 11);
  const int f = 4;
  auto affine = [](const float* g) { return 0.3f + 0.5f * g[0] - 0.2f * g[1] + 0.1f * g[2]; };
  Image coarse_guide(16, 12, 3), coarse_values(16, 12, 1), fine_truth(64, 48, 1);
  Mask coarse_domain(16, 12, 1, 0);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) {
      fine_truth.at(x, y) = affine(s.image.pixel(x, y));
      if (!s.domain.at(x, y)) continue;
      coarse_domain.at(x / f, y / f) = 1;
    }
  // Coarse guide: block means over the domain; values affine in it (means commute with affine maps).
  for (int cy = 0; cy < 12; ++cy)
    for (int cx = 0; cx < 16; ++cx) {
      double sum[3] = {0, 0, 0};
      int n = 0;
      for (int y = cy * f; y < cy * f + f; ++y)
        for (int x = cx * f; x < cx * f + f; ++x)
          if (s.domain.at(x, y)) {
            for (int c = 0; c < 3; ++c) sum[c] += s.image.at(x, y, c);
            ++n;
          }
      if (!n) continue;
      for (int c = 0; c < 3; ++c) coarse_guide.at(cx, cy, c) = static_cast<float>(sum[c] / n);
      coarse_values.at(cx, cy) = affine(coarse_guide.pixel(cx, cy));
    }
  const Image up = GuidedUpsample(coarse_guide, coarse_domain, coarse_values, s.image, s.domain, f, 1, 1e-7);
  EXPECT_LT(MaxAbsDiff(up, fine_truth, s.domain), 2e-3);
  EXPECT_THROW(GuidedUpsample(coarse_guide, coarse_domain, coarse_values, s.image, s.domain, 2, 1, 1e-7), Error);
}

TEST(Matting, CoarseSolvesFollowTheTruthWhereTheModelHolds) {
  // The two-colour blend: the coarse solve plus guided upsampling recovers the ramp.
  const Blend blend = TwoColourBlend(128, 96);
  for (int f : {2, 4}) {
    MattingOptions options;
    options.coarse_factor = f;
    const MatteResult r = SolveMatte(blend.guide, blend.domain, blend.truth, blend.constrained, options);
    EXPECT_TRUE(r.converged) << r.message;
    EXPECT_LT(MaxAbsDiff(r.alpha, blend.truth, blend.domain), f == 2 ? 0.02 : 0.05) << f;
  }
  // The shadowed scene: against the true penumbra the coarse solves do better than the full one
  // (the full-resolution matte follows albedo edges inside the band; docs/solvers.md).
  const Shadowed s = ShadowedScene(160, 120, 12);
  Mask band(160, 120, 1, 0);
  for (int i = 0; i < 160 * 120; ++i) band.data()[i] = s.domain.data()[i] && !s.constrained.data()[i];
  auto rms = [&](const Image& a) {
    double sum2 = 0;
    size_t n = 0;
    for (int i = 0; i < 160 * 120; ++i)
      if (band.data()[i]) sum2 += std::pow(a.data()[i] - s.visibility.data()[i], 2), ++n;
    return std::sqrt(sum2 / n);
  };
  MattingOptions options = FullResolution();
  const double full = rms(SolveMatte(s.image, s.domain, s.labels, s.constrained, options).alpha);
  options.coarse_factor = 4;
  const double coarse = rms(SolveMatte(s.image, s.domain, s.labels, s.constrained, options).alpha);
  EXPECT_LT(coarse, 0.11);  // measured 0.101 (full resolution: 0.153)
  EXPECT_LT(coarse, 0.8 * full);
}

// ---- Speed against error (docs/solvers.md). Not a test: run with
//   ./build/native/sunshift_tests --gtest_also_run_disabled_tests --gtest_filter='MattingBench.*'
namespace bench {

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

struct Errors {
  double rms = 0, max = 0;
};

Errors Compare(const Image& a, const Image& b, const Mask& where, double normalise) {
  Errors e;
  double sum2 = 0;
  size_t n = 0;
  for (int i = 0; i < a.width() * a.height(); ++i) {
    if (!where.data()[i]) continue;
    for (int c = 0; c < a.channels(); ++c) {
      const double d = std::abs(double(a.data()[i * a.channels() + c]) - b.data()[i * a.channels() + c]) / normalise;
      sum2 += d * d;
      e.max = std::max(e.max, d);
      ++n;
    }
  }
  e.rms = std::sqrt(sum2 / std::max<size_t>(n, 1));
  return e;
}

void Run(int w, int h, int repeat) {
  const Shadowed s = ShadowedScene(w, h, 21);
  Mask band(w, h, 1, 0);
  for (int i = 0; i < w * h; ++i) band.data()[i] = s.domain.data()[i] && !s.constrained.data()[i];
  // Sparse propagation: smooth RGB shading at one pixel in 50 of the domain.
  Image shading(w, h, 3);
  Mask vertices(w, h, 1, 0);
  std::mt19937 rng(5);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double u = double(x) / w, v = double(y) / h;
      shading.at(x, y, 0) = static_cast<float>(0.30 + 0.10 * std::sin(2 * M_PI * u) * std::cos(M_PI * v));
      shading.at(x, y, 1) = static_cast<float>(0.35 + 0.08 * std::cos(3 * M_PI * u * v));
      shading.at(x, y, 2) = static_cast<float>(0.45 + 0.12 * v * v);
      vertices.at(x, y) = s.domain.at(x, y) && rng() % 50 == 0;
    }
  double shading_rms = 0;
  for (float v : shading.values()) shading_rms += double(v) * v;
  shading_rms = std::sqrt(shading_rms / shading.values().size());

  // The sRGB-encoded guide of the comparison: the normalised linear image through the sRGB curve.
  Image srgb = s.image;
  {
    MattingOptions probe;
    const double scale = BuildMattingLaplacian(s.image, s.domain, probe.epsilon).guide_scale;
    for (float& v : srgb.values()) v = LinearToSrgb(static_cast<float>(v / scale));
  }

  struct Config {
    const char* name;
    int factor;
    double tolerance;
    int radius;
    double upsample_epsilon;
    int warm_factor;  // > 1: warm start the full solve from this coarse solve
    bool srgb_guide;  // tri-map only
  };
  const Config configs[] = {
      {"full 1e-4, cold", 1, 1e-4, 1, 1e-4, 0, false},     {"full 1e-6, cold", 1, 1e-6, 1, 1e-4, 0, false},
      {"full 1e-8, cold", 1, 1e-8, 1, 1e-4, 0, false},     {"full 1e-6, x4 warm", 1, 1e-6, 1, 1e-4, 4, false},
      {"x2", 2, 1e-6, 1, 1e-4, 0, false},                  {"x4", 4, 1e-6, 1, 1e-4, 0, false},
      {"x4, upsample r 2", 4, 1e-6, 2, 1e-4, 0, false},    {"x4, upsample eps 1e-3", 4, 1e-6, 1, 1e-3, 0, false},
      {"full 1e-6, x4 warm, sRGB", 1, 1e-6, 1, 1e-4, 4, true}, {"x4, sRGB guide", 4, 1e-6, 1, 1e-4, 0, true},
  };

  for (int which = 0; which < 2; ++which) {
    const bool trimap = which == 0;
    const Image& values = trimap ? s.labels : shading;
    const Mask& constrained = trimap ? s.constrained : vertices;
    MattingOptions options = trimap ? MattingOptions() : PropagationOptions();
    options.coarse_factor = 1;
    options.tolerance = 1e-9;
    options.max_iterations = 100000;
    options.warm_start_factor = 0;
    MatteResult reference;
    double cpu_ref = 0;
    const double t_ref =
        Seconds([&] { reference = SolveMatte(s.image, s.domain, values, constrained, options); }, 1, &cpu_ref);
    printf("\n%dx%d %s: reference (full, tol 1e-9) %.3f s wall, %.3f s cpu, %d iterations, converged %d\n", w, h,
           trimap ? "tri-map matte" : "sparse propagation (3 ch, 1/50)", t_ref, cpu_ref, reference.iterations,
           reference.converged);
    if (trimap)
      printf("  reference vs ground-truth v on the band: rms %.4f max %.4f\n",
             Compare(reference.alpha, s.visibility, band, 1.0).rms, Compare(reference.alpha, s.visibility, band, 1.0).max);
    printf("  %-26s %9s %8s %6s %10s %10s %10s\n", "solve", "wall [s]", "cpu [s]", "iters", "rms err", "max err",
           trimap ? "rms vs GT" : "");
    for (const Config& config : configs) {
      if (config.srgb_guide && !trimap) continue;
      options.coarse_factor = config.factor;
      options.tolerance = config.tolerance;
      options.upsample_radius = config.radius;
      options.upsample_epsilon = config.upsample_epsilon;
      options.warm_start_factor = config.warm_factor;
      const Image& guide = config.srgb_guide ? srgb : s.image;
      MatteResult r;
      double cpu = 0;
      const double t = Seconds([&] { r = SolveMatte(guide, s.domain, values, constrained, options); },
                               config.factor == 1 ? repeat : 3 * repeat, &cpu);
      const Errors e = Compare(r.alpha, reference.alpha, trimap ? band : s.domain, trimap ? 1.0 : shading_rms);
      printf("  %-26s %9.3f %8.3f %6d %10.2e %10.2e", config.name, t, cpu, r.iterations, e.rms, e.max);
      if (trimap) printf(" %10.4f", Compare(r.alpha, s.visibility, band, 1.0).rms);
      printf("\n");
    }
    fflush(stdout);
  }
}

}  // namespace bench

TEST(MattingBench, DISABLED_SpeedVsError) {
  const char* size = std::getenv("SUNSHIFT_BENCH_SIZE");  // "small", "large" or unset: both
  if (!size || std::string(size) != "large") bench::Run(320, 240, 5);
  if (!size || std::string(size) != "small") bench::Run(1155, 866, 2);
}

}  // namespace
}  // namespace sunshift
