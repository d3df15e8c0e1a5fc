#include "relight/relight.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Vector3d Sun(double elevation_deg, double azimuth_deg) {
  const double e = elevation_deg * kPi / 180.0, a = azimuth_deg * kPi / 180.0;
  return {std::cos(e) * std::sin(a), std::cos(e) * std::cos(a), std::sin(e)};
}

LightingModel Model(bool sky_fitted = true) {
  LightingModel m;
  m.sun_direction = Sun(40, 135);
  m.sun_color = {1.4, 1.35, 1.25};
  m.up = Eigen::Vector3d::UnitZ();
  m.sky_fitted = sky_fitted;
  m.turbidity = 3.0;
  m.sky_scale = {0.02, 0.025, 0.035};
  return m;
}

TEST(RelightWeights, AirMassMatchesKastenYoung) {
  EXPECT_NEAR(RelativeAirMass(kPi / 2), 1.0, 1e-3);
  EXPECT_NEAR(RelativeAirMass(30 * kPi / 180), 1.995, 0.01);  // ≈ 1 / sin 30° away from the horizon
  EXPECT_NEAR(RelativeAirMass(1e-9), 37.92, 0.05);           // Kasten & Young's horizon value
  EXPECT_THROW(RelativeAirMass(-0.01), Error);
}

TEST(RelightWeights, BlueIsScatteredMost) {
  const Eigen::Vector3d tau = AtmosphericOpticalDepth(3.0);
  EXPECT_LT(tau.x(), tau.y());
  EXPECT_LT(tau.y(), tau.z());
  EXPECT_NEAR(tau.y(), 0.0973 + (0.04608 * 3 - 0.04586) * std::pow(0.55, -1.3), 2e-3);  // Rayleigh at 550 nm ≈ 0.097
}

TEST(RelightWeights, PhotographedSunGivesUnitWeights) {
  for (const bool fitted : {true, false}) {
    const LightingModel m = Model(fitted);
    const RelightWeights w = DeriveRelightWeights(m, m.sun_direction, SunRadiance::kAtmosphere);
    EXPECT_TRUE(w.sun.isApprox(Eigen::Vector3d::Ones(), 1e-12));
    EXPECT_TRUE(w.sky.isApprox(Eigen::Vector3d::Ones(), 1e-12));
    EXPECT_TRUE(w.indirect.isApprox(Eigen::Vector3d::Ones(), 1e-12));
  }
}

TEST(RelightWeights, LowSunDimsAndReddens) {
  const LightingModel m = Model();
  std::string why;
  const RelightWeights low = DeriveRelightWeights(m, Sun(5, 135), SunRadiance::kAtmosphere, &why);
  EXPECT_LT(low.sun.z(), low.sun.y());
  EXPECT_LT(low.sun.y(), low.sun.x());
  EXPECT_LT(low.sun.x(), 1.0);
  EXPECT_LT(low.sky.z(), 1.0);                 // less sky light ...
  EXPECT_LT(low.sky.z(), low.sky.x());         // ... and redder
  EXPECT_LT(low.indirect.maxCoeff(), 1.0);
  EXPECT_NE(why.find("air mass"), std::string::npos);
  const RelightWeights high = DeriveRelightWeights(m, Sun(70, 135), SunRadiance::kAtmosphere);
  EXPECT_GT(high.sun.minCoeff(), 1.0);         // a higher sun goes through less air
  EXPECT_GT(high.indirect.minCoeff(), 1.0);
  const RelightWeights fixed = DeriveRelightWeights(m, Sun(5, 135), SunRadiance::kFixed);
  EXPECT_TRUE(fixed.sun.isApprox(Eigen::Vector3d::Ones()));
}

TEST(RelightWeights, SkyWeightIgnoresAzimuth) {
  // Horizontal sky irradiance does not depend on where around the horizon the sun is: a rotation
  // of the sun about "up" must leave w_sky at 1 up to the quadrature's error.
  const LightingModel m = Model();
  for (const double azimuth : {10.0, 100.0, 222.0}) {
    const RelightWeights w = DeriveRelightWeights(m, Sun(40, azimuth), SunRadiance::kAtmosphere);
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(w.sky[c], 1.0, 5e-3) << azimuth;
      EXPECT_NEAR(w.sun[c], 1.0, 1e-12);
    }
  }
}

TEST(RelightWeights, SunAtOrBelowTheHorizonIsAnError) {
  const LightingModel m = Model();
  for (const Eigen::Vector3d& sun : {Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, -0.2)}) {
    try {
      DeriveRelightWeights(m, sun, SunRadiance::kAtmosphere);
      FAIL() << "no error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("above the horizon"), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(DeriveRelightWeights(m, Eigen::Vector3d::Zero(), SunRadiance::kAtmosphere), Error);
}

TEST(RelightWeights, GrazingSunIsFinite) {
  const LightingModel m = Model();
  const RelightWeights w = DeriveRelightWeights(m, Sun(0.05, 135), SunRadiance::kAtmosphere);
  EXPECT_TRUE(w.sun.allFinite() && w.sky.allFinite() && w.indirect.allFinite());
  EXPECT_GT(w.sun.minCoeff(), 0.0);
  EXPECT_LT(w.sun.maxCoeff(), 0.2);
}

TEST(Recombine, ReproducesTheImageModel) {
  IntrinsicLayers l;
  l.reflectance = Image(2, 1, 3, 0.5f);
  l.sun_shading = Image(2, 1, 3, 0.0f);
  l.sky_shading = Image(2, 1, 3, 0.2f);
  l.indirect_shading = Image(2, 1, 3, 0.1f);
  Image input(2, 1, 3, 7.0f);
  Mask covered(2, 1, 1, 1);
  covered.at(1, 0) = 0;  // kept from the input
  Image v(2, 1, 1, 0.5f), cosine(2, 1, 1, 0.8f);
  // Normals at 0.8 to ω' = +z, and the same S_sun' given directly (L_sun · 0.8 per channel).
  Image normals(2, 1, 3, 0.0f), given(2, 1, 3, 0.0f);
  RelightWeights w;
  w.sun = {1.0, 0.5, 0.25};
  w.sky = {2.0, 1.0, 1.0};
  w.indirect = {1.0, 1.0, 3.0};
  const Eigen::Vector3d sun(1.0, 2.0, 4.0);
  for (int x = 0; x < 2; ++x) {
    normals.at(x, 0, 0) = 0.6f;
    normals.at(x, 0, 2) = 0.8f;
    for (int c = 0; c < 3; ++c) given.at(x, 0, c) = static_cast<float>(0.8 * sun[c]);
  }
  const NewSunShading forms[] = {NewSunShading::FromCosine(cosine, sun),
                                 NewSunShading::FromNormals(normals, Eigen::Vector3d::UnitZ(), sun),
                                 NewSunShading::Given(given)};
  for (const NewSunShading& form : forms) {
    Image out;
    const RecombineCounts counts =
        Recombine({input, covered, l.reflectance, l.sky_shading, l.indirect_shading, v, form, w}, &out);
    EXPECT_EQ(counts.covered, 1u);
    EXPECT_EQ(counts.shadowed, 0u);  // v' = 0.5 is not below 0.5
    for (int c = 0; c < 3; ++c) {
      const double expected = 0.5 * (w.indirect[c] * 0.1 + w.sky[c] * 0.2 + w.sun[c] * 0.5 * 0.8 * sun[c]);
      EXPECT_NEAR(out.at(0, 0, c), expected, 1e-6);
      EXPECT_EQ(out.at(1, 0, c), 7.0f);
    }
  }
}

TEST(Recombine, NonFiniteLayerValuesGiveZeroNotNaN) {
  const int w = 33, h = 17;  // several rows: the parallel pass and its counts
  Image input(w, h, 3, 1.0f), r(w, h, 3, 0.5f), sky(w, h, 3, 0.1f), ind(w, h, 3, 0.1f), cosine(w, h, 1, 1.0f);
  Image v(w, h, 1, 1.0f);
  Mask covered(w, h, 1, 1);
  r.at(3, 4, 1) = std::numeric_limits<float>::quiet_NaN();
  sky.at(5, 6, 2) = std::numeric_limits<float>::infinity();
  for (int x = 0; x < w; ++x) v.at(x, 9) = 0.0f;  // one shadowed row
  Image out;
  const RecombineCounts counts =
      Recombine({input, covered, r, sky, ind, v, NewSunShading::FromCosine(cosine, Eigen::Vector3d::Ones()), {}}, &out);
  for (const float x : out.values()) EXPECT_TRUE(std::isfinite(x));
  EXPECT_EQ(out.at(3, 4, 1), 0.0f);
  EXPECT_EQ(out.at(5, 6, 2), 0.0f);
  EXPECT_NEAR(out.at(3, 4, 0), 0.5 * (0.1 + 0.1 + 1.0), 1e-6);
  EXPECT_EQ(counts.covered, static_cast<size_t>(w) * h);
  EXPECT_EQ(counts.shadowed, static_cast<size_t>(w));
  Image wrong(w, h + 1, 1, 1.0f);
  EXPECT_THROW(Recombine({input, covered, r, sky, ind, wrong, NewSunShading::FromCosine(cosine, Eigen::Vector3d::Ones()), {}},
                         &out),
               InternalError);
}

}  // namespace
}  // namespace sunshift
