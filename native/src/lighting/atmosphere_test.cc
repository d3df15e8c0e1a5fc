#include "lighting/atmosphere.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"
#include "lighting/sky_model.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;
const Eigen::Vector3d kUp(0, 0, 1);

// Unit vector at `elevation_deg` above the horizon and `azimuth_deg` from +X towards +Y.
Eigen::Vector3d Direction(double elevation_deg, double azimuth_deg) {
  const double e = elevation_deg * kPi / 180.0, a = azimuth_deg * kPi / 180.0;
  return {std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e)};
}

const Eigen::Vector3d kSun = Direction(40, 0);  // the courtyard's sun elevation

double MaxRelativeDifference(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return (a - b).cwiseQuotient(b).cwiseAbs().maxCoeff();
}

TEST(AtmosphereSky, QuadratureConverges) {
  // The default quadrature against a 16x / 16x finer one, over the directions that matter: zenith,
  // near the sun, grazing, anti-solar. Measured: <= 0.45 % up to the standard clear sky (a = 1;
  // the courtyard fits 1.15), 1.3 % away from the horizon in haze (a = 30), and 6.4 % on grazing
  // rays in haze, whose aerosol optical depth is then ~80: a region the single-scattering model
  // does not describe well anyway.
  const AtmosphereQuadrature fine{768, 256};
  for (double a : {0.03, 1.0, 30.0})
    for (const Eigen::Vector3d& d : {Direction(90, 0), Direction(45, 10), Direction(1, 90), Direction(0.2, 180),
                                     Direction(20, 180)}) {
      const Eigen::Vector3d coarse = AtmosphereSkyRgb(d, kSun, kUp, a);
      const Eigen::Vector3d reference = AtmosphereSkyRgb(d, kSun, kUp, a, fine);
      const double bound = a <= 1.0 ? 0.005 : d.z() > 0.1 ? 0.015 : 0.07;
      EXPECT_LT(MaxRelativeDifference(coarse, reference), bound) << "a = " << a << ", d = " << d.transpose();
    }
}

TEST(AtmosphereSky, PathsMatchTheSingleDirectionModel) {
  const std::vector<Eigen::Vector3d> directions = {Direction(90, 0), Direction(10, 30), Direction(60, 200)};
  const AtmospherePaths paths(directions, kSun, kUp);
  ASSERT_EQ(paths.size(), 3u);
  for (size_t i = 0; i < directions.size(); ++i)
    EXPECT_EQ(paths.Radiance(i, 2.5), AtmosphereSkyRgb(directions[i], kSun, kUp, 2.5));
}

TEST(AtmosphereSky, SymmetricAboutTheSunsVerticalPlane) {
  for (double azimuth : {15.0, 70.0, 150.0}) {
    const Eigen::Vector3d left = AtmosphereSkyRgb(Direction(25, azimuth), kSun, kUp, 1.0);
    const Eigen::Vector3d right = AtmosphereSkyRgb(Direction(25, -azimuth), kSun, kUp, 1.0);
    EXPECT_LT(MaxRelativeDifference(left, right), 1e-9);
  }
}

TEST(AtmosphereSky, TheFrameDoesNotMatter) {
  // The same sky in a tilted world frame: rotate sun, up and direction together.
  const Eigen::Vector3d axis = Eigen::Vector3d(1, 2, 3).normalized();
  const double angle = 0.7;
  const Eigen::Matrix3d r = (Eigen::Matrix3d() << std::cos(angle) + axis.x() * axis.x() * (1 - std::cos(angle)),
                             axis.x() * axis.y() * (1 - std::cos(angle)) - axis.z() * std::sin(angle),
                             axis.x() * axis.z() * (1 - std::cos(angle)) + axis.y() * std::sin(angle),
                             axis.y() * axis.x() * (1 - std::cos(angle)) + axis.z() * std::sin(angle),
                             std::cos(angle) + axis.y() * axis.y() * (1 - std::cos(angle)),
                             axis.y() * axis.z() * (1 - std::cos(angle)) - axis.x() * std::sin(angle),
                             axis.z() * axis.x() * (1 - std::cos(angle)) - axis.y() * std::sin(angle),
                             axis.z() * axis.y() * (1 - std::cos(angle)) + axis.x() * std::sin(angle),
                             std::cos(angle) + axis.z() * axis.z() * (1 - std::cos(angle)))
                                .finished();
  const Eigen::Vector3d d = Direction(30, 120);
  EXPECT_LT(MaxRelativeDifference(AtmosphereSkyRgb(r * d, r * kSun, r * kUp, 3.0),
                                  AtmosphereSkyRgb(d, kSun, kUp, 3.0)),
            1e-9);
}

TEST(AtmosphereSky, BehavesLikeAClearSky) {
  // Nearly pure Rayleigh: the zenith is blue (B > G > R) and the horizon whiter than the zenith.
  const Eigen::Vector3d zenith = AtmosphereSkyRgb(kUp, kSun, kUp, 0.03);
  const Eigen::Vector3d horizon = AtmosphereSkyRgb(Direction(2, 90), kSun, kUp, 0.03);
  EXPECT_GT(zenith[2], 1.5 * zenith[1]);
  EXPECT_GT(zenith[1], zenith[0]);
  EXPECT_LT(horizon[2] / horizon[0], zenith[2] / zenith[0]);
  // More aerosol: a brighter, whiter circumsolar region relative to the sky opposite the sun
  // (the Mie forward lobe that Preetham's model could not follow on the courtyard, issue 4).
  auto contrast = [](double a) {
    return AtmosphereSkyRgb(Direction(40, 10), kSun, kUp, a).sum() /
           AtmosphereSkyRgb(Direction(40, 180), kSun, kUp, a).sum();
  };
  EXPECT_GT(contrast(10.0), 2.0 * contrast(0.1));
  const Eigen::Vector3d near_sun_hazy = AtmosphereSkyRgb(Direction(40, 10), kSun, kUp, 10.0);
  const Eigen::Vector3d near_sun_clear = AtmosphereSkyRgb(Direction(40, 10), kSun, kUp, 0.1);
  EXPECT_LT(near_sun_hazy[2] / near_sun_hazy[0], near_sun_clear[2] / near_sun_clear[0]);
}

TEST(AtmosphereSky, BelowTheHorizonIsTheHorizon) {
  EXPECT_EQ(AtmosphereSkyRgb(Direction(-30, 60), kSun, kUp, 1.0), AtmosphereSkyRgb(Direction(0, 60), kSun, kUp, 1.0));
  EXPECT_TRUE(AtmosphereSkyRgb(-kUp, kSun, kUp, 1.0).allFinite());
}

TEST(AtmosphereSky, RejectsBadInput) {
  EXPECT_THROW(AtmosphereSkyRgb(kUp, kSun, kUp, 0.0), Error);
  EXPECT_THROW(AtmosphereSkyRgb(kUp, kSun, kUp, 100.0), Error);
  EXPECT_THROW(AtmosphereSkyRgb(kUp, kSun, kUp, std::nan("")), Error);
  EXPECT_THROW(AtmosphereSkyRgb(Eigen::Vector3d::Zero(), kSun, kUp, 1.0), Error);
  EXPECT_THROW(AtmosphereSkyRgb(kUp, Direction(-5, 0), kUp, 1.0), Error);
  EXPECT_THROW(AtmosphereSkyRgb(kUp, kSun, Eigen::Vector3d(0, 0, std::nan("")), 1.0), Error);
  EXPECT_THROW(AtmosphereSkyRgb(kUp, kSun, kUp, 1.0, AtmosphereQuadrature{0, 16}), Error);
}

// Samples of k ⊙ AtmosphereSkyRgb(a) below `max_elevation_deg`, each channel times
// (1 + noise · N(0, 1)): a camera that sees only the low sky, as on the courtyard.
std::vector<SkySample> LowSkySamples(double a, const Eigen::Vector3d& k, double max_elevation_deg, double noise) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<Eigen::Vector3d> directions;
  while (directions.size() < 400) {
    const Eigen::Vector3d d = Direction(1 + uniform(rng) * (max_elevation_deg - 1), uniform(rng) * 360);
    if (d.dot(kSun) < std::cos(5 * kPi / 180)) directions.push_back(d);
  }
  const AtmospherePaths paths(directions, kSun, kUp);
  std::vector<SkySample> samples;
  for (size_t i = 0; i < directions.size(); ++i) {
    Eigen::Vector3d radiance = k.cwiseProduct(paths.Radiance(i, a));
    for (int c = 0; c < 3; ++c) radiance[c] *= 1 + noise * normal(rng);
    samples.push_back({directions[i], radiance, 1.0});
  }
  return samples;
}

TEST(FitAtmosphereSky, RecoversAerosolAndScaleFromTheLowSky) {
  const Eigen::Vector3d k(0.8, 1.0, 1.3);
  for (double a : {0.3, 1.0, 6.0}) {
    const AtmosphereSkyFit fit = FitAtmosphereSky(LowSkySamples(a, k, 30, 0.0), kSun, kUp);
    ASSERT_TRUE(fit.converged) << fit.message;
    EXPECT_NEAR(std::log10(fit.aerosol_density), std::log10(a), 2e-3) << fit.message;
    EXPECT_LT(MaxRelativeDifference(fit.scale, k), 1e-3);
    EXPECT_LT(fit.rms_relative_residual, 1e-3);
    EXPECT_EQ(fit.samples_used, 400u);
  }
}

TEST(FitAtmosphereSky, NoisySamplesStillPredictTheUnseenZenith) {
  // 3 % per-channel noise on the sky below 30°: the unseen zenith and the sky near the sun come
  // out within 3 %.
  const Eigen::Vector3d k(0.8, 1.0, 1.3);
  const AtmosphereSkyFit fit = FitAtmosphereSky(LowSkySamples(2.0, k, 30, 0.03), kSun, kUp);
  ASSERT_TRUE(fit.converged) << fit.message;
  // The residual is relative to ‖A‖ (all channels), so 3 % per channel gives about 3 %.
  EXPECT_NEAR(fit.rms_relative_residual, 0.03, 0.005);
  for (const Eigen::Vector3d& d : {kUp, Direction(50, 15)}) {
    const Eigen::Vector3d truth = k.cwiseProduct(AtmosphereSkyRgb(d, kSun, kUp, 2.0));
    const Eigen::Vector3d estimate = fit.scale.cwiseProduct(AtmosphereSkyRgb(d, kSun, kUp, fit.aerosol_density));
    EXPECT_LT(MaxRelativeDifference(estimate, truth), 0.03) << d.transpose();
  }
}

TEST(FitAtmosphereSky, TooFewSamplesIsReportedNotFitted) {
  std::vector<SkySample> samples = LowSkySamples(1.0, Eigen::Vector3d::Ones(), 30, 0.0);
  samples.resize(5);
  const AtmosphereSkyFit fit = FitAtmosphereSky(samples, kSun, kUp);
  EXPECT_FALSE(fit.converged);
  EXPECT_EQ(fit.samples_used, 5u);
  EXPECT_TRUE(std::isnan(fit.rms_relative_residual));
  EXPECT_EQ(fit.scale, Eigen::Vector3d::Zero());
  EXPECT_NE(fit.message.find("skipped"), std::string::npos);
}

TEST(FitAtmosphereSky, RejectsBadOptions) {
  const std::vector<SkySample> samples = LowSkySamples(1.0, Eigen::Vector3d::Ones(), 30, 0.0);
  AtmosphereFitOptions o;
  o.min_aerosol = 0.0;
  EXPECT_THROW(FitAtmosphereSky(samples, kSun, kUp, o), Error);
  o = {};
  o.initial_aerosol = 50;
  EXPECT_THROW(FitAtmosphereSky(samples, kSun, kUp, o), Error);
  o = {};
  o.scan_step = 0;
  EXPECT_THROW(FitAtmosphereSky(samples, kSun, kUp, o), Error);
  EXPECT_THROW(FitAtmosphereSky(samples, Direction(-1, 0), kUp), Error);
}

}  // namespace
}  // namespace sunshift
