#include "relight/relight.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "core/error.h"
#include "testing/sun.h"

namespace sunshift {
namespace {

using testing::kPi;
using testing::Sun;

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

TEST(RelightWeights, SkyWeightFallsAndReddensAsTheSunLowers) {
  const LightingModel m = Model();
  Eigen::Vector3d previous = Eigen::Vector3d::Constant(2.0);
  for (const double elevation : {60.0, 40.0, 25.0, 10.0, 3.0}) {
    const RelightWeights w = DeriveRelightWeights(m, Sun(elevation, 135), SunRadiance::kFixed);
    if (elevation < 40.0) {  // below the photographed sun: less sky light, and redder
      EXPECT_LT(w.sky.maxCoeff(), 1.0) << elevation;
      EXPECT_GT(w.sky.x(), w.sky.z()) << elevation;
    }
    EXPECT_TRUE((w.sky.array() < previous.array()).all()) << elevation;
    previous = w.sky;
  }
}

TEST(RelightWeights, HalfDegreeSunIsFiniteAndBelowTheHorizonIsAnError) {
  const LightingModel m = Model();
  for (const SunRadiance radiance : {SunRadiance::kAtmosphere, SunRadiance::kFixed}) {
    const RelightWeights w = DeriveRelightWeights(m, Sun(0.5, 135), radiance);
    EXPECT_TRUE(w.sun.allFinite() && w.sky.allFinite() && w.indirect.allFinite());
    EXPECT_GT(w.sky.minCoeff(), 0.0);
    EXPECT_LT(w.sky.maxCoeff(), 1.0);
    EXPECT_GT(w.indirect.minCoeff(), 0.0);
    EXPECT_LT(w.indirect.maxCoeff(), 1.0);
    EXPECT_THROW(DeriveRelightWeights(m, Sun(-0.5, 135), radiance), Error);
  }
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

// Delta cosine. A pixel whose proxy normal faces away from the sun while stage 6 measured a sun
// shading S_sun = L_sun · c there takes the normal nearest to the proxy's with that cosine.
TEST(MeasuredSunNormals, WrongProxyNormalTakesTheMeasuredCosine) {
  const Eigen::Vector3d omega = Sun(40, 135), color(1.4, 1.35, 1.25);
  const Eigen::Vector3f omega_f = omega.cast<float>();
  // Pixel 0: proxy normal 30° past grazing, away from the sun; S_sun measured at c = 0.6.
  // Pixel 1: an ordinary sun-facing pixel, S_sun = L_sun · n·ω as stage 6 writes it.
  // Pixel 2: attached shadow the layers agree with (S_sun = 0). Pixel 3: n = −ω exactly, c = 0.5.
  // Pixel 4: not covered. Pixel 5: a corrupt S_sun (NaN).
  const Eigen::Vector3d across = omega.unitOrthogonal();
  const Eigen::Vector3d away = (std::cos(120 * kPi / 180) * omega + std::sin(120 * kPi / 180) * across).normalized();
  const Eigen::Vector3d facing = (0.7 * omega + std::sqrt(1 - 0.49) * across).normalized();
  Image normals(6, 1, 3, 0.0f), sun_shading(6, 1, 3, 0.0f);
  Mask covered(6, 1, 1, 1);
  covered.at(4, 0) = 0;
  const Eigen::Vector3d n[6] = {away, facing, away, -omega, facing, facing};
  for (int x = 0; x < 6; ++x)
    for (int c = 0; c < 3; ++c) normals.at(x, 0, c) = static_cast<float>(n[x][c]);
  const float facing_cosine =
      std::max(0.0f, Eigen::Map<const Eigen::Vector3f>(normals.pixel(1, 0)).dot(omega_f));  // stage 6's float cosine
  for (int c = 0; c < 3; ++c) {
    sun_shading.at(0, 0, c) = static_cast<float>(0.6 * color[c]);
    sun_shading.at(1, 0, c) = static_cast<float>(color[c]) * facing_cosine;
    sun_shading.at(3, 0, c) = static_cast<float>(0.5 * color[c]);
    sun_shading.at(4, 0, c) = static_cast<float>(0.9 * color[c]);
  }
  sun_shading.at(5, 0, 1) = std::numeric_limits<float>::quiet_NaN();
  const EffectiveSunNormals e = MeasuredSunNormals(normals, covered, sun_shading, color, omega);
  EXPECT_EQ(e.changed, (std::vector<int>{0, 3}));
  for (const int x : {1, 2, 4, 5})
    for (int c = 0; c < 3; ++c) EXPECT_EQ(e.normal_world.at(x, 0, c), normals.at(x, 0, c)) << x;  // bit for bit
  const Eigen::Vector3d n0 = Eigen::Map<const Eigen::Vector3f>(e.normal_world.pixel(0, 0)).cast<double>();
  EXPECT_NEAR(n0.norm(), 1.0, 1e-6);
  EXPECT_NEAR(n0.dot(omega), 0.6, 1e-6);
  EXPECT_NEAR(n0.dot(away.cross(omega).normalized()), 0.0, 1e-6);  // turned in the plane of n and ω ...
  EXPECT_NEAR(std::acos(n0.dot(away)), 120 * kPi / 180 - std::acos(0.6), 1e-5);  // ... by the least angle
  const Eigen::Vector3d n3 = Eigen::Map<const Eigen::Vector3f>(e.normal_world.pixel(3, 0)).cast<double>();
  EXPECT_NEAR(n3.norm(), 1.0, 1e-6);
  EXPECT_NEAR(n3.dot(omega), 0.5, 1e-6);
  for (const float v : e.normal_world.values()) EXPECT_TRUE(std::isfinite(v));
  // No sun colour: no cosine can be measured; the proxy's normals stay.
  EXPECT_TRUE(MeasuredSunNormals(normals, covered, sun_shading, Eigen::Vector3d::Zero(), omega).changed.empty());
  EXPECT_THROW(MeasuredSunNormals(normals, covered, Image(5, 1, 3, 0.0f), color, omega), InternalError);
}

// The relit S_sun' of such a pixel follows the measured shading: with the true normal in the plane
// of the proxy's and ω, n_e is the true normal, so for every new sun S_sun' = L_sun · max(0, n_true·ω');
// at ω' = ω, I = R · S comes back exactly.
TEST(MeasuredSunNormals, RelitSunShadingFollowsTheMeasuredSurface) {
  const Eigen::Vector3d omega = Sun(40, 135), color(1.4, 1.35, 1.25);
  const Eigen::Vector3d across = omega.unitOrthogonal();
  const Eigen::Vector3d proxy = (std::cos(110 * kPi / 180) * omega + std::sin(110 * kPi / 180) * across).normalized();
  const Eigen::Vector3d truth = (std::cos(50 * kPi / 180) * omega + std::sin(50 * kPi / 180) * across).normalized();
  Image normals(1, 1, 3), sun_shading(1, 1, 3), sky(1, 1, 3, 0.05f), ind(1, 1, 3, 0.02f), r(1, 1, 3), photo(1, 1, 3);
  const Mask covered(1, 1, 1, 1);
  const Image v(1, 1, 1, 1.0f);
  for (int c = 0; c < 3; ++c) {
    normals.at(0, 0, c) = static_cast<float>(proxy[c]);
    sun_shading.at(0, 0, c) = static_cast<float>(color[c] * truth.dot(omega));
    photo.at(0, 0, c) = 0.3f + 0.1f * c;
    r.at(0, 0, c) = photo.at(0, 0, c) / (sun_shading.at(0, 0, c) + sky.at(0, 0, c) + ind.at(0, 0, c));
  }
  const EffectiveSunNormals e = MeasuredSunNormals(normals, covered, sun_shading, color, omega);
  ASSERT_EQ(e.changed.size(), 1u);
  for (const Eigen::Vector3d& sun : {omega, Sun(40, 145), Sun(40, 175), Sun(55, 135), Sun(25, 135), Sun(10, 300)}) {
    Image out;
    Recombine({photo, covered, r, sky, ind, v, NewSunShading::FromNormals(e.normal_world, sun, color), {}}, &out);
    for (int c = 0; c < 3; ++c) {
      const double s_new = color[c] * std::max(0.0, truth.dot(sun));
      EXPECT_NEAR(out.at(0, 0, c), r.at(0, 0, c) * (sky.at(0, 0, c) + ind.at(0, 0, c) + s_new), 1e-5);
      if (sun == omega) {
        EXPECT_NEAR(out.at(0, 0, c), photo.at(0, 0, c), 1e-6 * photo.at(0, 0, c));
      }
    }
  }
}

// Grazing and zero cosines: measured cosines of 0, 1e-7 and 1, normals at ±90° to ω, suns at the
// horizon's edge: every effective normal unit and finite, every relit value finite and >= 0.
TEST(MeasuredSunNormals, GrazingAndZeroCosinesStayFinite) {
  const Eigen::Vector3d omega = Sun(1e-3, 135), color(1.0, 0.9, 0.8);
  const Eigen::Vector3d across = omega.unitOrthogonal();
  const double cosines[] = {0.0, 1e-7, 1e-3, 1.0, 1.5};
  const double angles[] = {0.0, 89.9999, 90.0, 90.0001, 180.0};
  const int w = 5, h = 5;
  Image normals(w, h, 3), sun_shading(w, h, 3), flat(w, h, 3, 0.1f), photo(w, h, 3, 0.2f);
  const Mask covered(w, h, 1, 1);
  const Image v(w, h, 1, 1.0f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double a = angles[x] * kPi / 180;
      const Eigen::Vector3d n = std::cos(a) * omega + std::sin(a) * across;
      for (int c = 0; c < 3; ++c) {
        normals.at(x, y, c) = static_cast<float>(n[c]);
        sun_shading.at(x, y, c) = static_cast<float>(cosines[y] * color[c]);
      }
    }
  const EffectiveSunNormals e = MeasuredSunNormals(normals, covered, sun_shading, color, omega);
  for (int p = 0; p < w * h; ++p) {
    const Eigen::Vector3f n = Eigen::Map<const Eigen::Vector3f>(e.normal_world.data() + 3 * p);
    EXPECT_TRUE(n.allFinite()) << p;
    EXPECT_NEAR(n.norm(), 1.0f, 1e-5f) << p;
  }
  for (const Eigen::Vector3d& sun : {omega, Sun(1e-6, 135), Sun(89.999, 0), Sun(0.5, 315)}) {
    Image out;
    Recombine({photo, covered, flat, flat, flat, v, NewSunShading::FromNormals(e.normal_world, sun, color), {}}, &out);
    for (const float x : out.values()) EXPECT_TRUE(std::isfinite(x) && x >= 0.0f);
  }
}

}  // namespace
}  // namespace sunshift
