#include "lighting/solar_position.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Golden, Colorado: the SPA report's test case (Reda & Andreas 2004, NREL/TP-560-34302, table A4.1).
constexpr double kGoldenLatitude = 39.742476, kGoldenLongitude = -105.1786;

// --- Parsing ---------------------------------------------------------------------------------

void ExpectUtc(const UtcTime& t, int year, int month, int day, int hour, int minute, double second) {
  EXPECT_EQ(t.year, year);
  EXPECT_EQ(t.month, month);
  EXPECT_EQ(t.day, day);
  EXPECT_EQ(t.hour, hour);
  EXPECT_EQ(t.minute, minute);
  EXPECT_NEAR(t.second, second, 1e-12);
}

TEST(ParseIso8601, ConvertsOffsetsToUtc) {
  ExpectUtc(ParseIso8601("2003-10-17T12:30:30-07:00"), 2003, 10, 17, 19, 30, 30);
  ExpectUtc(ParseIso8601("2003-10-17T12:30:30Z"), 2003, 10, 17, 12, 30, 30);
  ExpectUtc(ParseIso8601("2003-10-17T12:30:30.250+00:00"), 2003, 10, 17, 12, 30, 30.25);
  ExpectUtc(ParseIso8601("2021-06-01T08:15:00+05:45"), 2021, 6, 1, 2, 30, 0);
  // Across a day, a month, a year, and a leap day.
  ExpectUtc(ParseIso8601("2003-10-17T23:30:00-07:00"), 2003, 10, 18, 6, 30, 0);
  ExpectUtc(ParseIso8601("2000-01-01T00:30:00+01:00"), 1999, 12, 31, 23, 30, 0);
  ExpectUtc(ParseIso8601("2004-02-28T23:00:00-02:00"), 2004, 2, 29, 1, 0, 0);
  ExpectUtc(ParseIso8601("2003-02-28T23:00:00-02:00"), 2003, 3, 1, 1, 0, 0);
  ExpectUtc(ParseIso8601("2000-03-01T00:10:00+00:20"), 2000, 2, 29, 23, 50, 0);
  ExpectUtc(ParseIso8601("2100-03-01T01:00:00+02:00"), 2100, 2, 28, 23, 0, 0);  // 2100: no leap day
}

TEST(ParseIso8601, ErrorsNameTheString) {
  for (const std::string text :
       {"2003-10-17T12:30:30", "2003-10-17T12:30:30.5", "2003-10-17 12:30:30Z", "2003-02-29T00:00:00Z",
        "2003-13-01T00:00:00Z", "2003-10-17T24:00:00Z", "2003-10-17T12:60:00Z", "2003-10-17T12:30:30+0700",
        "2003-10-17T12:30:30+07", "2003-10-17T12:30:30.Z", "2003-10-17T12:30:30Zjunk", "17/10/2003 12:30",
        "2003-10-17T12:30:30+25:00", ""}) {
    try {
      ParseIso8601(text);
      ADD_FAILURE() << "accepted '" << text << "'";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("'" + text + "'"), std::string::npos) << e.what();
    }
  }
  try {
    ParseIso8601("2003-10-17T12:30:30");
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("offset"), std::string::npos) << e.what();
  }
}

// --- Solar position --------------------------------------------------------------------------

TEST(SolarPosition, MatchesTheSpaReportTestCase) {
  // SPA report: 2003-10-17 12:30:30 at UTC−7, 820 mbar, 11 °C → topocentric zenith 50.11162°
  // (refraction included), azimuth 194.34024° eastward from north. (Its 1830.14 m elevation and
  // ΔT = 67 s are not PSA inputs; both shift the result by well under 0.001°.)
  // Tolerance from PSA's published accuracy, 0.5 arcmin = 0.0083° in the direction of the sun for
  // 1999–2015: the zenith angle error is bounded by it, an azimuth error δ moves the sun by
  // δ·sin(zenith), so azimuth gets 0.0083° / sin(50.1°) = 0.0108°.
  // Measured: zenith +0.0020°, azimuth −0.0014°.
  const SolarPosition p =
      ComputeSolarPosition(kGoldenLatitude, kGoldenLongitude, "2003-10-17T12:30:30-07:00", 820, 11);
  const double tolerance_deg = 0.5 / 60.0;
  EXPECT_NEAR(p.zenith_deg, 50.11162, tolerance_deg);
  EXPECT_NEAR(p.azimuth_deg, 194.34024, tolerance_deg / std::sin(50.11162 * kPi / 180.0));
  EXPECT_NEAR(p.elevation_deg, 90.0 - p.zenith_deg, 1e-12);
}

TEST(SolarPosition, RefractionFollowsSpa) {
  // Without an atmosphere the zenith is PSA's geometric one; with 820 mbar and 11 °C at e₀ ≈ 39.9°
  // SPA's formula lifts the sun by (820/1010)·(283/284)·1.02/(60·tan(40.13°)) ≈ 0.0162°.
  const std::string time = "2003-10-17T12:30:30-07:00";
  const SolarPosition vacuum = ComputeSolarPosition(kGoldenLatitude, kGoldenLongitude, time, 0, 11);
  const SolarPosition air = ComputeSolarPosition(kGoldenLatitude, kGoldenLongitude, time, 820, 11);
  const double e0 = vacuum.elevation_deg;
  const double expected =
      820.0 / 1010.0 * 283.0 / 284.0 * 1.02 / (60.0 * std::tan((e0 + 10.3 / (e0 + 5.11)) * kPi / 180.0));
  EXPECT_NEAR(expected, 0.0162, 0.0002);
  EXPECT_NEAR(air.elevation_deg - vacuum.elevation_deg, expected, 1e-12);
  EXPECT_EQ(air.azimuth_deg, vacuum.azimuth_deg);
  // At the horizon (e₀ ≈ 0.08° at 17:14) SPA's formula gives ≈ 0.47° at 1010 mbar and 10 °C; it still
  // applies at e₀ = −0.67° (17:18) and stops below −0.8334° (17:20, e₀ = −1.05°).
  const auto lift = [](const std::string& t) {
    return ComputeSolarPosition(kGoldenLatitude, kGoldenLongitude, t, 1010, 10).elevation_deg -
           ComputeSolarPosition(kGoldenLatitude, kGoldenLongitude, t, 0, 10).elevation_deg;
  };
  EXPECT_NEAR(lift("2003-10-17T17:14:00-07:00"), 0.47, 0.01);
  EXPECT_NEAR(lift("2003-10-17T17:18:00-07:00"), 0.59, 0.01);
  EXPECT_EQ(lift("2003-10-17T17:20:00-07:00"), 0.0);
}

TEST(SolarPosition, EquinoxNoonAtTheEquatorIsNearTheZenith) {
  // 2003-03-21: the equinox was at 01:00 UT, so the declination is ≈ +0.2° at noon; the equation
  // of time (−7.3 min) puts solar noon at Greenwich at ≈ 12:07 UT. Scan the day by the minute.
  double best_zenith = 180;
  int best_minute = -1;
  for (int minute = 11 * 60; minute <= 13 * 60; ++minute) {
    UtcTime t;
    t.year = 2003, t.month = 3, t.day = 21, t.hour = minute / 60, t.minute = minute % 60;
    const double zenith = ComputeSolarPosition(0.0, 0.0, t).zenith_deg;
    if (zenith < best_zenith) best_zenith = zenith, best_minute = minute;
  }
  EXPECT_LT(best_zenith, 0.5);
  EXPECT_NEAR(best_minute, 12 * 60 + 7, 2);
  EXPECT_LT(ComputeSolarPosition(0.0, 0.0, "2003-03-21T12:00:00Z").zenith_deg, 2.5);
}

TEST(SolarPosition, BelowTheHorizonAtLocalMidnight) {
  // Golden at 00:30 local time in October: the sun is ~58° below the horizon, 45 min past its
  // lowest point (due north, ≈ 23:45 local), and no refraction is applied below −0.83°.
  const SolarPosition p =
      ComputeSolarPosition(kGoldenLatitude, kGoldenLongitude, "2003-10-18T00:30:00-07:00");
  EXPECT_LT(p.elevation_deg, -50.0);
  EXPECT_GT(p.zenith_deg, 140.0);
  const double from_north = std::min(p.azimuth_deg, 360.0 - p.azimuth_deg);
  EXPECT_LT(from_north, 25.0) << p.azimuth_deg;
  const SolarPosition vacuum =
      ComputeSolarPosition(kGoldenLatitude, kGoldenLongitude, "2003-10-18T00:30:00-07:00", 0, 10);
  EXPECT_EQ(p.zenith_deg, vacuum.zenith_deg);
  // Equator at midnight UT on the equinox: straight down (nadir within a degree or so).
  EXPECT_GT(ComputeSolarPosition(0.0, 0.0, "2003-03-21T00:07:00Z").zenith_deg, 178.0);
}

TEST(SolarPosition, AzimuthIsEastwardFromNorth) {
  // Morning at the equator on the equinox: sun in the east (azimuth ≈ 90°), ~15° high at 07:07 UT.
  const SolarPosition morning = ComputeSolarPosition(0.0, 0.0, "2003-03-21T07:07:00Z");
  EXPECT_NEAR(morning.azimuth_deg, 90.0, 1.0);
  EXPECT_NEAR(morning.elevation_deg, 15.0, 0.5);
  const SolarPosition evening = ComputeSolarPosition(0.0, 0.0, "2003-03-21T17:07:00Z");
  EXPECT_NEAR(evening.azimuth_deg, 270.0, 1.0);
  // Noon in the north: sun due south; in the southern winter noon: due north, 90 − 34 − 23.4 high.
  const SolarPosition golden_noon =
      ComputeSolarPosition(kGoldenLatitude, kGoldenLongitude, "2003-06-21T13:02:00-06:00");
  EXPECT_NEAR(golden_noon.azimuth_deg, 180.0, 3.0);
  const SolarPosition cape_town = ComputeSolarPosition(-33.92, 18.42, "2003-06-21T12:50:00+02:00");
  EXPECT_LT(std::min(cape_town.azimuth_deg, 360.0 - cape_town.azimuth_deg), 3.0) << cape_town.azimuth_deg;
  EXPECT_NEAR(cape_town.elevation_deg, 90.0 - 33.92 - 23.44, 0.3);
}

TEST(SolarPosition, RejectsInvalidInput) {
  const std::string time = "2003-10-17T12:30:30-07:00";
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(ComputeSolarPosition(90.5, 0.0, time), Error);
  EXPECT_THROW(ComputeSolarPosition(-91.0, 0.0, time), Error);
  EXPECT_THROW(ComputeSolarPosition(0.0, 180.5, time), Error);
  EXPECT_THROW(ComputeSolarPosition(0.0, -181.0, time), Error);
  EXPECT_THROW(ComputeSolarPosition(nan, 0.0, time), Error);
  EXPECT_THROW(ComputeSolarPosition(0.0, nan, time), Error);
  EXPECT_THROW(ComputeSolarPosition(0.0, 0.0, time, -1.0), Error);
  EXPECT_THROW(ComputeSolarPosition(0.0, 0.0, time, 1010, -300), Error);
  EXPECT_THROW(ComputeSolarPosition(0.0, 0.0, "2003-10-17T12:30:30"), Error);
  UtcTime bad;
  bad.month = 2, bad.day = 30;
  EXPECT_THROW(ComputeSolarPosition(0.0, 0.0, bad), Error);
  EXPECT_NO_THROW(ComputeSolarPosition(90.0, 180.0, time));  // the bounds themselves are valid
  EXPECT_NO_THROW(ComputeSolarPosition(-90.0, -180.0, time));
}

// --- Scene direction -------------------------------------------------------------------------

SolarPosition At(double azimuth_deg, double elevation_deg) {
  SolarPosition p;
  p.azimuth_deg = azimuth_deg;
  p.elevation_deg = elevation_deg;
  p.zenith_deg = 90.0 - elevation_deg;
  return p;
}

void ExpectVector(const Eigen::Vector3d& v, const Eigen::Vector3d& expected) {
  EXPECT_LT((v - expected).norm(), 1e-12) << v.transpose() << " vs " << expected.transpose();
}

TEST(SunDirection, EastIsNorthCrossUp) {
  const Eigen::Vector3d up(0, 0, 1), north(0, 1, 0);
  ExpectVector(SunDirectionFromPosition(At(0, 0), up, north), {0, 1, 0});
  ExpectVector(SunDirectionFromPosition(At(90, 0), up, north), {1, 0, 0});  // east = +X
  ExpectVector(SunDirectionFromPosition(At(180, 0), up, north), {0, -1, 0});
  ExpectVector(SunDirectionFromPosition(At(270, 0), up, north), {-1, 0, 0});
  ExpectVector(SunDirectionFromPosition(At(123, 90), up, north), {0, 0, 1});
  const double s = std::sqrt(0.5);
  ExpectVector(SunDirectionFromPosition(At(90, 45), up, north), {s, 0, s});
  ExpectVector(SunDirectionFromPosition(At(0, -30), up, north), {0, std::sqrt(0.75), -0.5});
  // Y up, north = −Z (a Blender camera's forward): east is still +X.
  ExpectVector(SunDirectionFromPosition(At(90, 0), {0, 1, 0}, {0, 0, -1}), {1, 0, 0});
  // North is projected onto the horizontal plane and normalised; lengths do not matter.
  ExpectVector(SunDirectionFromPosition(At(30, 20), {0, 0, 5}, {0, 2, 1.5}),
               SunDirectionFromPosition(At(30, 20), up, north));
}

TEST(SunDirection, MorningSunIsInTheEast) {
  const SolarPosition morning = ComputeSolarPosition(0.0, 0.0, "2003-03-21T07:07:00Z");
  const Eigen::Vector3d d = SunDirectionFromPosition(morning, {0, 0, 1}, {0, 1, 0});
  EXPECT_NEAR(d.norm(), 1.0, 1e-12);
  EXPECT_GT(d.x(), 0.95);
  EXPECT_LT(std::abs(d.y()), 0.03);
  EXPECT_NEAR(d.z(), std::sin(morning.elevation_deg * kPi / 180.0), 1e-12);
}

TEST(SunDirection, RejectsDegenerateFrames) {
  EXPECT_THROW(SunDirectionFromPosition(At(0, 30), {0, 0, 1}, {0, 0, 2}), Error);  // north ∥ up
  EXPECT_THROW(SunDirectionFromPosition(At(0, 30), {0, 0, 1}, {0, 0, -1}), Error);
  EXPECT_THROW(SunDirectionFromPosition(At(0, 30), {0, 0, 0}, {0, 1, 0}), Error);
  EXPECT_THROW(SunDirectionFromPosition(At(0, 30), {0, 0, 1}, {0, 0, 0}), Error);
  EXPECT_THROW(SunDirectionFromPosition(At(std::nan(""), 30), {0, 0, 1}, {0, 1, 0}), Error);
}

}  // namespace
}  // namespace sunshift
