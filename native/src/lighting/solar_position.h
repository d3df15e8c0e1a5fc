// Sun position from place and time, for scene.json's {"latitude", "longitude", "time"} sun.
//
// Algorithm: PSA (Blanco-Muriel, Alarcón-Padilla, López-Moratalla, Lara-Coira, "Computing the
// solar vector", Solar Energy 70(5), 2001): low-order ecliptic coordinates of the sun from the
// days since J2000.0, then local hour angle and parallax. Its authors give an accuracy of 0.5 arcmin
// (0.0083°) in the solar vector for 1999–2015; it drifts slowly outside those years (the same
// authors' 2020 update refits the coefficients for 2020–2050). PSA has no refraction: the
// correction NREL's SPA applies (Reda & Andreas 2004) is added on top. NREL's SPA code is not
// redistributable and is not used.
#pragma once

#include <Eigen/Core>
#include <string>

namespace sunshift {

// A UTC instant on the proleptic Gregorian calendar.
struct UtcTime {
  int year = 2000;
  int month = 1;      // 1..12
  int day = 1;        // 1..31
  int hour = 0;       // 0..23
  int minute = 0;     // 0..59
  double second = 0;  // [0, 60)
};

// Parses "YYYY-MM-DDThh:mm:ss[.fff](Z|±hh:mm)" and converts it to UTC (the offset may move the
// date across a day, month or year). The offset is required: a local time without one is
// ambiguous, so it is an Error naming the string, as is any other deviation from the format or an
// invalid date (2003-02-29, month 13, 24:00:00).
UtcTime ParseIso8601(const std::string& text);

struct SolarPosition {
  double zenith_deg = 0;     // topocentric, refraction included
  double azimuth_deg = 0;    // eastward from north, [0, 360)
  double elevation_deg = 0;  // 90 − zenith_deg
};

// PSA + parallax + SPA's refraction, applied as SPA does while the geometric elevation is at least
// −0.8334° (the sun's radius 0.2667° plus the 0.5667° refraction at the horizon), none below.
// Pressure in millibar (0 = no atmosphere), temperature in °C. Throws Error for latitude outside
// [−90, 90], longitude outside [−180, 180] (east positive), non-finite values, an invalid UtcTime,
// a negative pressure or a temperature at or below −273 °C (the refraction divides by 273 + T).
SolarPosition ComputeSolarPosition(double latitude_deg, double longitude_deg, const UtcTime& time,
                                   double pressure_mbar = 1010, double temperature_c = 10);
// Same, with the time as an ISO-8601 string with offset (see ParseIso8601).
SolarPosition ComputeSolarPosition(double latitude_deg, double longitude_deg, const std::string& iso_time,
                                   double pressure_mbar = 1010, double temperature_c = 10);

// Unit vector towards the sun in a scene frame where `up` is the zenith and `north` points north
// (it is projected onto the horizontal plane and normalised). East = north × up, so the frame
// (east, north, up) is right-handed: up = +Z, north = +Y gives east = +X. Throws Error for zero or
// non-finite vectors or a north parallel to up. The sun may be below the horizon (z < 0 then).
Eigen::Vector3d SunDirectionFromPosition(const SolarPosition& position, const Eigen::Vector3d& up,
                                         const Eigen::Vector3d& north);

}  // namespace sunshift
