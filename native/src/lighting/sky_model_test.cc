#include "lighting/sky_model.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;
const Eigen::Vector3d kUp(0, 0, 1);

double Radians(double degrees) { return degrees * kPi / 180.0; }

// Unit vector at `elevation_deg` above the horizon and `azimuth_deg` from +X towards +Y.
Eigen::Vector3d Direction(double elevation_deg, double azimuth_deg) {
  const double e = Radians(elevation_deg), a = Radians(azimuth_deg);
  return {std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e)};
}

// Rec. 709 / sRGB luminance (the Y row of the inverse of the XYZ → linear sRGB matrix).
double Luminance(const Eigen::Vector3d& rgb) {
  return 0.2126729 * rgb[0] + 0.7151522 * rgb[1] + 0.0721750 * rgb[2];
}

// `count` directions uniform over the upper hemisphere (elevation > 1°), outside a 5° cone around
// the sun (the sun's disc and aureole are not in the model), inside `patch_half_angle_deg` of
// `patch_centre` when given.
std::vector<Eigen::Vector3d> SkyDirections(size_t count, const Eigen::Vector3d& sun, unsigned seed,
                                           const Eigen::Vector3d& patch_centre = Eigen::Vector3d::Zero(),
                                           double patch_half_angle_deg = 180) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<Eigen::Vector3d> directions;
  const Eigen::Vector3d centre = patch_centre.isZero() ? kUp : patch_centre.normalized();
  while (directions.size() < count) {
    const Eigen::Vector3d d = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    if (d.z() < std::sin(Radians(1.0))) continue;
    if (d.dot(sun) > std::cos(Radians(5.0))) continue;
    if (d.dot(centre) < std::cos(Radians(patch_half_angle_deg))) continue;
    directions.push_back(d);
  }
  return directions;
}

// Samples of k ⊙ PreethamSkyRgb(T), each channel times (1 + noise · N(0, 1)).
std::vector<SkySample> ModelSamples(const std::vector<Eigen::Vector3d>& directions,
                                    const Eigen::Vector3d& sun, double turbidity, const Eigen::Vector3d& k,
                                    double noise, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<SkySample> samples;
  for (const Eigen::Vector3d& d : directions) {
    Eigen::Vector3d radiance = k.cwiseProduct(PreethamSkyRgb(d, sun, kUp, turbidity));
    for (int c = 0; c < 3; ++c) radiance[c] *= 1.0 + noise * normal(rng);
    samples.push_back({d, radiance, 1.0});
  }
  return samples;
}

double MaxRelativeError(const Eigen::Vector3d& estimate, const Eigen::Vector3d& truth) {
  return (estimate - truth).cwiseQuotient(truth).cwiseAbs().maxCoeff();
}

// --- The model -------------------------------------------------------------------------------

TEST(PreethamSky, ZenithIsPreethamsZenithValue) {
  // T = 3, sun 30° high (θ_s = 60°): Preetham's appendix A.2 polynomials give
  // Y_z = 5.139156 kcd/m², x_z = 0.244929, y_z = 0.252573, i.e. linear sRGB (3.152368, 5.235554,
  // 10.038313) (computed by hand from the published coefficients). At the zenith F(0, θ_s)/F(0, θ_s) = 1.
  const Eigen::Vector3d rgb = PreethamSkyRgb(kUp, Direction(30, 0), kUp, 3.0);
  EXPECT_NEAR(rgb[0], 3.152368, 1e-5);
  EXPECT_NEAR(rgb[1], 5.235554, 1e-5);
  EXPECT_NEAR(rgb[2], 10.038313, 1e-5);
  EXPECT_NEAR(Luminance(rgb), 5.139156, 1e-5);
  EXPECT_NEAR(rgb[0] / rgb.sum(), 0.2, 0.1);  // bluish: less red than grey
  EXPECT_GT(rgb[2], rgb[1]);
  EXPECT_GT(rgb[1], rgb[0]);
}

TEST(PreethamSky, IsInvariantToVectorLengthsAndFrame) {
  const Eigen::Vector3d sun = Direction(40, 10), d = Direction(25, 130);
  const Eigen::Vector3d reference = PreethamSkyRgb(d, sun, kUp, 4.0);
  EXPECT_LT((PreethamSkyRgb(3.0 * d, 0.5 * sun, 7.0 * kUp, 4.0) - reference).norm(), 1e-12);
  // Same configuration in a Y-up frame (x, y, z) -> (x, z, -y).
  auto to_y_up = [](const Eigen::Vector3d& v) { return Eigen::Vector3d(v.x(), v.z(), -v.y()); };
  EXPECT_LT((PreethamSkyRgb(to_y_up(d), to_y_up(sun), Eigen::Vector3d(0, 1, 0), 4.0) - reference).norm(),
            1e-12);
}

TEST(PreethamSky, BrighterTowardsTheSunThanNinetyDegreesAway) {
  // T = 3, sun 30° high; directions at the same elevation (so the same gradation term) at
  // γ = 20° and γ = 90° from the sun: azimuth difference Δ with cos γ = sin²e + cos²e·cos Δ.
  const double e = Radians(30);
  const auto azimuth_at = [e](double gamma_deg) {
    return std::acos((std::cos(Radians(gamma_deg)) - std::sin(e) * std::sin(e)) /
                     (std::cos(e) * std::cos(e))) *
           180.0 / kPi;
  };
  const Eigen::Vector3d sun = Direction(30, 0);
  const Eigen::Vector3d near_sun = Direction(30, azimuth_at(20)), quarter = Direction(30, azimuth_at(90));
  EXPECT_NEAR(std::acos(near_sun.dot(sun)), Radians(20.0), 1e-9);
  EXPECT_NEAR(std::acos(quarter.dot(sun)), Radians(90.0), 1e-9);
  const double y_near = Luminance(PreethamSkyRgb(near_sun, sun, kUp, 3.0));
  const double y_quarter = Luminance(PreethamSkyRgb(quarter, sun, kUp, 3.0));
  EXPECT_GT(y_near, 2.0 * y_quarter);
  // Along the almucantar the sky darkens monotonically from γ = 20° to γ = 90°.
  double previous = y_near;
  for (double gamma = 25; gamma <= 90; gamma += 5) {
    const double y = Luminance(PreethamSkyRgb(Direction(30, azimuth_at(gamma)), sun, kUp, 3.0));
    EXPECT_LT(y, previous) << "gamma " << gamma;
    previous = y;
  }
}

TEST(PreethamSky, TurbidityBrightensTheZenithAndFlattensTheHorizonGradient) {
  // Preetham's zenith luminance grows with T (haze scatters more light) at every sun height; the
  // Perez gradation 1 + A·exp(B / cos θ) makes a clear sky's horizon much brighter than its zenith
  // and flattens as T grows. Measured at a sun 30° high, horizon 90° in azimuth from the sun:
  // horizon/zenith = 4.49 (T = 2), 1.46 (3), 1.03 (4), 0.80 (6), 0.74 (8), 0.74 (10).
  const Eigen::Vector3d sun = Direction(30, 0), horizon = Direction(0.5, 90);
  double previous_zenith = 0, previous_ratio = 1e9;
  for (double t : {2.0, 3.0, 4.0, 6.0, 8.0, 10.0}) {
    const double zenith = Luminance(PreethamSkyRgb(kUp, sun, kUp, t));
    const double ratio = Luminance(PreethamSkyRgb(horizon, sun, kUp, t)) / zenith;
    EXPECT_GT(zenith, previous_zenith) << "T " << t;
    EXPECT_LT(ratio, previous_ratio) << "T " << t;
    previous_zenith = zenith;
    previous_ratio = ratio;
  }
  EXPECT_NEAR(
      Luminance(PreethamSkyRgb(horizon, sun, kUp, 2.0)) / Luminance(PreethamSkyRgb(kUp, sun, kUp, 2.0)), 4.49,
      0.05);
  // Hazier skies are whiter: the zenith's blue/red ratio drops with T.
  const Eigen::Vector3d clear = PreethamSkyRgb(kUp, sun, kUp, 2.0),
                        hazy = PreethamSkyRgb(kUp, sun, kUp, 10.0);
  EXPECT_GT(clear[2] / clear[0], 3.0);
  EXPECT_LT(hazy[2] / hazy[0], 1.5);
}

TEST(PreethamSky, BelowTheHorizonIsClampedToTheHorizonValue) {
  // A direction below the horizon gives the value of the direction with cos θ = kSkyHorizonCos and
  // the same angle γ to the sun (found by turning in azimuth: cos γ = sin e_s sin e + cos e_s cos e cos Δ).
  const double sun_elevation = 20;
  const Eigen::Vector3d sun = Direction(sun_elevation, 0);
  const double clamp_elevation = std::asin(kSkyHorizonCos) * 180.0 / kPi;
  for (double elevation : {0.0, -10.0, -60.0}) {
    const Eigen::Vector3d below = Direction(elevation, 120);
    const double cos_gamma = below.dot(sun);
    const double cos_delta = (cos_gamma - std::sin(Radians(sun_elevation)) * kSkyHorizonCos) /
                             (std::cos(Radians(sun_elevation)) * std::cos(Radians(clamp_elevation)));
    ASSERT_LE(std::abs(cos_delta), 1.0);
    const Eigen::Vector3d at_clamp = Direction(clamp_elevation, std::acos(cos_delta) * 180.0 / kPi);
    ASSERT_NEAR(at_clamp.dot(sun), cos_gamma, 1e-12);
    const Eigen::Vector3d expected = PreethamSkyRgb(at_clamp, sun, kUp, 4.0);
    const Eigen::Vector3d value = PreethamSkyRgb(below, sun, kUp, 4.0);
    EXPECT_TRUE(value.allFinite());
    EXPECT_GT(value.minCoeff(), 0.0);
    EXPECT_LT(MaxRelativeError(value, expected), 1e-9) << "elevation " << elevation;
  }
}

TEST(PreethamSky, IsFiniteAndPositiveOverItsWholeDomain) {
  // Brute force over Preetham's range: every T, sun height and direction (below the horizon too).
  // Only towards a sun on the horizon does the chromaticity leave the sRGB gamut (clipped to 0).
  size_t evaluated = 0, clipped = 0;
  for (double t = kMinSkyTurbidity; t <= kMaxSkyTurbidity; t += 0.83) {
    for (double sun_elevation : {0.0, 2.0, 10.0, 30.0, 60.0, 89.0, 90.0}) {
      const Eigen::Vector3d sun = Direction(sun_elevation, 0);
      for (double elevation = -90; elevation <= 90; elevation += 7.5) {
        for (double azimuth = 0; azimuth < 360; azimuth += 15) {
          const Eigen::Vector3d d = Direction(elevation, azimuth);
          const Eigen::Vector3d rgb = PreethamSkyRgb(d, sun, kUp, t);
          ASSERT_TRUE(rgb.allFinite());
          ASSERT_GE(rgb.minCoeff(), 0.0);
          ++evaluated;
          if (rgb.minCoeff() > 0.0) continue;
          ++clipped;
          EXPECT_EQ(sun_elevation, 0.0);
          EXPECT_LT(std::acos(std::min(1.0, d.dot(sun))), Radians(3.0));
        }
      }
    }
  }
  EXPECT_EQ(evaluated, 11u * 7u * 25u * 24u);
  EXPECT_LE(clipped, 11u);
}

TEST(PreethamSky, RejectsInvalidInput) {
  const Eigen::Vector3d sun = Direction(30, 0);
  EXPECT_THROW(PreethamSkyRgb(kUp, Direction(-1, 0), kUp, 3.0), Error);  // sun below the horizon
  EXPECT_NO_THROW(PreethamSkyRgb(kUp, Direction(0, 0), kUp, 3.0));       // at the horizon: allowed
  EXPECT_THROW(PreethamSkyRgb(kUp, sun, kUp, 1.5), Error);               // outside [1.7, 10]
  EXPECT_THROW(PreethamSkyRgb(kUp, sun, kUp, 12.0), Error);
  EXPECT_THROW(PreethamSkyRgb(kUp, sun, kUp, std::nan("")), Error);
  EXPECT_THROW(PreethamSkyRgb(Eigen::Vector3d::Zero(), sun, kUp, 3.0), Error);
  EXPECT_THROW(PreethamSkyRgb(kUp, sun, Eigen::Vector3d(0, 0, std::nan("")), 3.0), Error);
  try {
    PreethamSkyRgb(kUp, Direction(-5, 0), kUp, 3.0);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("below the horizon"), std::string::npos) << e.what();
  }
}

// --- The fit ---------------------------------------------------------------------------------

const Eigen::Vector3d kScale(0.8, 1.0, 1.3);

TEST(FitSky, RecoversTurbidityAndScaleFromExactSamples) {
  const Eigen::Vector3d sun = Direction(35, 20);
  const std::vector<Eigen::Vector3d> directions = SkyDirections(500, sun, 1);
  for (double t : {2.5, 4.0, 7.0}) {
    const SkyFit fit = FitSky(ModelSamples(directions, sun, t, kScale, 0.0, 2), sun, kUp);
    EXPECT_TRUE(fit.converged) << fit.message;
    EXPECT_EQ(fit.samples_used, 500u);
    EXPECT_NEAR(fit.turbidity, t, 0.05) << fit.message;
    EXPECT_LT(MaxRelativeError(fit.scale, kScale), 0.01) << fit.scale.transpose();
    EXPECT_LT(fit.rms_relative_residual, 1e-5);  // ~0, limited by the 1e-4 tolerance on T
    EXPECT_GT(fit.iterations, 0);
    EXPECT_LE(fit.iterations, SkyFitOptions().max_iterations);
  }
}

TEST(FitSky, NoisySamplesGiveTurbidityWithinHalf) {
  const Eigen::Vector3d sun = Direction(35, 20);
  const std::vector<Eigen::Vector3d> directions = SkyDirections(500, sun, 3);
  for (double t : {2.5, 4.0, 7.0}) {
    const SkyFit fit = FitSky(ModelSamples(directions, sun, t, kScale, 0.05, 4), sun, kUp);
    EXPECT_TRUE(fit.converged) << fit.message;
    EXPECT_NEAR(fit.turbidity, t, 0.5) << fit.message;
    EXPECT_LT(MaxRelativeError(fit.scale, kScale), 0.05) << fit.scale.transpose();
  }
}

TEST(FitSky, ConvergesOnSamplesFromASixtyDegreePatch) {
  // A 60°-wide cap (30° half-angle) centred 40° high and 120° in azimuth from the sun.
  const Eigen::Vector3d sun = Direction(35, 20), centre = Direction(40, 140);
  const std::vector<Eigen::Vector3d> directions = SkyDirections(300, sun, 5, centre, 30);
  for (double t : {2.5, 4.0, 7.0}) {
    const SkyFit exact = FitSky(ModelSamples(directions, sun, t, kScale, 0.0, 6), sun, kUp);
    EXPECT_TRUE(exact.converged) << exact.message;
    EXPECT_NEAR(exact.turbidity, t, 0.05) << exact.message;
    EXPECT_LT(MaxRelativeError(exact.scale, kScale), 0.01);
    const SkyFit noisy = FitSky(ModelSamples(directions, sun, t, kScale, 0.05, 7), sun, kUp);
    EXPECT_TRUE(noisy.converged) << noisy.message;
    EXPECT_NEAR(noisy.turbidity, t, 0.5) << noisy.message;
  }
}

TEST(FitSky, ResidualIsZeroForExactDataAndGrowsWithNoise) {
  const Eigen::Vector3d sun = Direction(50, -30);
  const std::vector<Eigen::Vector3d> directions = SkyDirections(400, sun, 8);
  double previous = -1;
  for (double noise : {0.0, 0.01, 0.05, 0.15}) {
    const SkyFit fit = FitSky(ModelSamples(directions, sun, 4.0, kScale, noise, 9), sun, kUp);
    EXPECT_GT(fit.rms_relative_residual, previous) << "noise " << noise;
    // Relative: per-channel noise σ gives ‖r‖/‖A‖ ≈ σ (a little less: k and T absorb some of it).
    if (noise == 0.0) {
      EXPECT_LT(fit.rms_relative_residual, 1e-5);
    } else {
      EXPECT_NEAR(fit.rms_relative_residual, noise, 0.25 * noise) << "noise " << noise;
    }
    previous = fit.rms_relative_residual;
  }
}

TEST(FitSky, ScanFindsTheGlobalMinimum) {
  // A smooth non-Preetham sky seen through a 60° patch, sun 50° high: eq. 3.4 has a local minimum
  // at T ≈ 4.0, where a local search from t₀ = 3.5 stops, and a lower one at the bound T = 10.
  const Eigen::Vector3d sun = Direction(50, 0);
  std::vector<SkySample> samples;
  for (const Eigen::Vector3d& d : SkyDirections(200, sun, 20, Direction(40, 60), 30))
    samples.push_back({d, Eigen::Vector3d(1 + 0.5 * d.z(), 1.2 + 0.3 * d.z(), 1.5 * (1 + d.z())), 1.0});
  SkyFitOptions local;
  local.max_turbidity = 7;
  const SkyFit near_start = FitSky(samples, sun, kUp, local);
  const SkyFit fit = FitSky(samples, sun, kUp);
  ASSERT_TRUE(near_start.converged && fit.converged);
  EXPECT_NEAR(near_start.turbidity, 4.0, 0.5);  // an interior minimum, not the bound 7
  EXPECT_NEAR(fit.turbidity, kMaxSkyTurbidity, 1e-3) << fit.message;
  EXPECT_LT(fit.rms_relative_residual, near_start.rms_relative_residual - 0.005);
}

TEST(FitSky, IsInvariantToTheExposureOfTheSamples) {
  // The relative residual makes the fit independent of the radiance units: ×1000 scales k only.
  const Eigen::Vector3d sun = Direction(35, 20);
  std::vector<SkySample> samples = ModelSamples(SkyDirections(200, sun, 10), sun, 5.0, kScale, 0.05, 11);
  const SkyFit fit = FitSky(samples, sun, kUp);
  for (SkySample& s : samples) s.radiance *= 1000.0;
  const SkyFit bright = FitSky(samples, sun, kUp);
  EXPECT_NEAR(bright.turbidity, fit.turbidity, 1e-6);
  EXPECT_LT(MaxRelativeError(bright.scale, 1000.0 * fit.scale), 1e-6);
  EXPECT_NEAR(bright.rms_relative_residual, fit.rms_relative_residual, 1e-9);
}

TEST(FitSky, TooFewSamplesReturnsNotConvergedForAConstantSkyFallback) {
  const Eigen::Vector3d sun = Direction(35, 20);
  std::vector<SkySample> samples = ModelSamples(SkyDirections(10, sun, 12), sun, 4.0, kScale, 0.0, 13);
  // Unusable samples do not count: below the horizon, black, NaN, zero weight, zero direction.
  samples.push_back({Direction(-10, 0), Eigen::Vector3d(1, 1, 1), 1.0});
  samples.push_back({Direction(30, 90), Eigen::Vector3d::Zero(), 1.0});
  samples.push_back({Direction(30, 90), Eigen::Vector3d(std::nan(""), 1, 1), 1.0});
  samples.push_back({Direction(30, 90), Eigen::Vector3d(1, 1, 1), 0.0});
  samples.push_back({Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 1, 1), 1.0});
  for (int i = 0; i < 10; ++i) samples.push_back({Direction(-1 - i, 10 * i), Eigen::Vector3d(1, 1, 1), 1.0});
  const SkyFit fit = FitSky(samples, sun, kUp);
  EXPECT_FALSE(fit.converged);
  EXPECT_EQ(fit.samples_used, 10u);
  EXPECT_EQ(fit.turbidity, 3.5);
  EXPECT_EQ(fit.scale, Eigen::Vector3d::Zero());
  EXPECT_TRUE(std::isnan(fit.rms_relative_residual));
  EXPECT_NE(fit.message.find("constant sky"), std::string::npos) << fit.message;
  EXPECT_NE(fit.message.find("10 usable"), std::string::npos) << fit.message;
  EXPECT_FALSE(FitSky({}, sun, kUp).converged);
}

TEST(FitSky, SunBelowTheHorizonAndBadOptionsThrow) {
  const Eigen::Vector3d sun = Direction(35, 20);
  const std::vector<SkySample> samples = ModelSamples(SkyDirections(50, sun, 14), sun, 4.0, kScale, 0.0, 15);
  EXPECT_THROW(FitSky(samples, Direction(-2, 20), kUp), Error);
  EXPECT_THROW(FitSky(samples, sun, Eigen::Vector3d::Zero()), Error);
  SkyFitOptions options;
  options.min_turbidity = 1.0;  // below Preetham's range
  EXPECT_THROW(FitSky(samples, sun, kUp, options), Error);
  options = {};
  options.initial_turbidity = 11;
  EXPECT_THROW(FitSky(samples, sun, kUp, options), Error);
  options = {};
  options.tolerance = 0;
  EXPECT_THROW(FitSky(samples, sun, kUp, options), Error);
  options = {};
  options.max_iterations = 0;
  EXPECT_THROW(FitSky(samples, sun, kUp, options), Error);
  options = {};
  options.scan_step = 0;
  EXPECT_THROW(FitSky(samples, sun, kUp, options), Error);
}

TEST(FitSky, IterationCapReportsNotConvergedWithTheBestSoFar) {
  const Eigen::Vector3d sun = Direction(35, 20);
  const std::vector<SkySample> samples = ModelSamples(SkyDirections(200, sun, 16), sun, 4.0, kScale, 0.0, 17);
  SkyFitOptions options;
  options.max_iterations = 1;
  const SkyFit fit = FitSky(samples, sun, kUp, options);
  EXPECT_FALSE(fit.converged);
  EXPECT_EQ(fit.iterations, 1);
  EXPECT_NE(fit.message.find("max_iterations"), std::string::npos) << fit.message;
  EXPECT_NEAR(fit.turbidity, 4.0, 0.25);  // still inside the best scan cell
}

TEST(FitSky, BoundedToPreethamsRange) {
  // A sky hazier than T = 10 cannot be represented: the fit stops at the bound and says so.
  const Eigen::Vector3d sun = Direction(35, 20);
  const std::vector<SkySample> samples = ModelSamples(SkyDirections(200, sun, 18), sun, 9.0, kScale, 0.0, 19);
  SkyFitOptions options;
  options.max_turbidity = 6.0;
  const SkyFit fit = FitSky(samples, sun, kUp, options);
  EXPECT_TRUE(fit.converged);
  EXPECT_NEAR(fit.turbidity, 6.0, options.tolerance);
  EXPECT_NE(fit.message.find("upper bound"), std::string::npos) << fit.message;
}

}  // namespace
}  // namespace sunshift
