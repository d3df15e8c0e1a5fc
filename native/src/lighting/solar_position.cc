#include "lighting/solar_position.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "core/error.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kRadiansPerDegree = kPi / 180.0;

bool IsLeapYear(int year) { return (year % 4 == 0 && year % 100 != 0) || year % 400 == 0; }

int DaysInMonth(int year, int month) {
  constexpr int kDays[] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  return month == 2 && IsLeapYear(year) ? 29 : kDays[month - 1];
}

// Days since 1970-01-01 of a proleptic Gregorian date, and back (H. Hinnant's civil calendar
// algorithms: 400-year eras starting on 1 March, so the leap day is the last day of a year).
int64_t DaysFromCivil(int year, int month, int day) {
  const int64_t y = static_cast<int64_t>(year) - (month <= 2 ? 1 : 0);
  const int64_t era = (y >= 0 ? y : y - 399) / 400;
  const int64_t year_of_era = y - era * 400;
  const int64_t day_of_year = (153 * (month + (month > 2 ? -3 : 9)) + 2) / 5 + day - 1;
  const int64_t day_of_era = year_of_era * 365 + year_of_era / 4 - year_of_era / 100 + day_of_year;
  return era * 146097 + day_of_era - 719468;
}

void CivilFromDays(int64_t days, int& year, int& month, int& day) {
  days += 719468;
  const int64_t era = (days >= 0 ? days : days - 146096) / 146097;
  const int64_t day_of_era = days - era * 146097;
  const int64_t year_of_era =
      (day_of_era - day_of_era / 1460 + day_of_era / 36524 - day_of_era / 146096) / 365;
  const int64_t day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
  const int64_t mp = (5 * day_of_year + 2) / 153;  // month counted from March
  day = static_cast<int>(day_of_year - (153 * mp + 2) / 5 + 1);
  month = static_cast<int>(mp < 10 ? mp + 3 : mp - 9);
  year = static_cast<int>(year_of_era + era * 400 + (month <= 2 ? 1 : 0));
}

// Reads `count` decimal digits at text[pos]; false if any is not a digit.
bool ReadDigits(const std::string& text, size_t pos, size_t count, int& value) {
  if (pos + count > text.size()) return false;
  value = 0;
  for (size_t i = pos; i < pos + count; ++i) {
    if (text[i] < '0' || text[i] > '9') return false;
    value = value * 10 + (text[i] - '0');
  }
  return true;
}

// Empty when valid, else what is wrong.
std::string CheckUtcTime(const UtcTime& t) {
  if (t.month < 1 || t.month > 12) return Format("month ", t.month, " is not in 1..12");
  if (t.day < 1 || t.day > DaysInMonth(t.year, t.month))
    return Format("day ", t.day, " does not exist in ", t.year, "-", t.month);
  if (t.hour < 0 || t.hour > 23) return Format("hour ", t.hour, " is not in 0..23");
  if (t.minute < 0 || t.minute > 59) return Format("minute ", t.minute, " is not in 0..59");
  if (!(t.second >= 0.0 && t.second < 60.0)) return Format("second ", t.second, " is not in [0, 60)");
  return {};
}

// Julian date (UT) of a UTC instant: JD 2440587.5 is 1970-01-01T00:00:00Z.
double JulianDate(const UtcTime& t) {
  const double hours = t.hour + (t.minute + t.second / 60.0) / 60.0;
  return static_cast<double>(DaysFromCivil(t.year, t.month, t.day)) + 2440587.5 + hours / 24.0;
}

void CheckFinite(double value, const char* name) {
  if (!std::isfinite(value)) throw Error(Format("solar position: ", name, " is not finite"));
}

}  // namespace

UtcTime ParseIso8601(const std::string& text) {
  const auto fail = [&text](const std::string& why) {
    return Error(Format("time '", text, "': ", why,
                        " (expected ISO-8601 YYYY-MM-DDThh:mm:ss[.fff] with Z or ±hh:mm)"));
  };
  UtcTime local;
  int second = 0;
  if (text.size() < 19 || !ReadDigits(text, 0, 4, local.year) || text[4] != '-' ||
      !ReadDigits(text, 5, 2, local.month) || text[7] != '-' || !ReadDigits(text, 8, 2, local.day) ||
      text[10] != 'T' || !ReadDigits(text, 11, 2, local.hour) || text[13] != ':' ||
      !ReadDigits(text, 14, 2, local.minute) || text[16] != ':' || !ReadDigits(text, 17, 2, second))
    throw fail("not a date and time");
  local.second = second;
  size_t pos = 19;
  if (pos < text.size() && text[pos] == '.') {
    ++pos;
    double scale = 0.1;
    const size_t first_digit = pos;
    for (; pos < text.size() && text[pos] >= '0' && text[pos] <= '9'; ++pos, scale *= 0.1)
      local.second += (text[pos] - '0') * scale;
    if (pos == first_digit) throw fail("no digits after the decimal point");
  }
  if (pos >= text.size()) throw fail("no UTC offset; a local time is ambiguous, add Z or ±hh:mm");
  int offset_minutes = 0;
  if (text[pos] == 'Z') {
    ++pos;
  } else if (text[pos] == '+' || text[pos] == '-') {
    int offset_hours = 0, offset_mins = 0;
    if (!ReadDigits(text, pos + 1, 2, offset_hours) || pos + 3 >= text.size() || text[pos + 3] != ':' ||
        !ReadDigits(text, pos + 4, 2, offset_mins))
      throw fail("malformed UTC offset");
    if (offset_hours > 23 || offset_mins > 59) throw fail("UTC offset out of range");
    offset_minutes = (text[pos] == '-' ? -1 : 1) * (offset_hours * 60 + offset_mins);
    pos += 6;
  } else {
    throw fail("no UTC offset; a local time is ambiguous, add Z or ±hh:mm");
  }
  if (pos != text.size()) throw fail("unexpected characters after the UTC offset");
  const std::string invalid = CheckUtcTime(local);
  if (!invalid.empty()) throw fail(invalid);

  // UTC = local − offset, carried across days with a floor division.
  const int64_t minutes = static_cast<int64_t>(local.hour) * 60 + local.minute - offset_minutes;
  const int64_t day_shift = minutes >= 0 ? minutes / 1440 : -((-minutes + 1439) / 1440);
  const int64_t minute_of_day = minutes - day_shift * 1440;
  UtcTime utc = local;
  CivilFromDays(DaysFromCivil(local.year, local.month, local.day) + day_shift, utc.year, utc.month, utc.day);
  utc.hour = static_cast<int>(minute_of_day / 60);
  utc.minute = static_cast<int>(minute_of_day % 60);
  return utc;
}

SolarPosition ComputeSolarPosition(double latitude_deg, double longitude_deg, const UtcTime& time,
                                   double pressure_mbar, double temperature_c) {
  CheckFinite(latitude_deg, "latitude");
  CheckFinite(longitude_deg, "longitude");
  CheckFinite(pressure_mbar, "pressure");
  CheckFinite(temperature_c, "temperature");
  if (latitude_deg < -90.0 || latitude_deg > 90.0)
    throw Error(Format("solar position: latitude ", latitude_deg, " deg is outside [-90, 90]"));
  if (longitude_deg < -180.0 || longitude_deg > 180.0)
    throw Error(
        Format("solar position: longitude ", longitude_deg, " deg is outside [-180, 180] (east positive)"));
  if (pressure_mbar < 0.0)
    throw Error(Format("solar position: pressure ", pressure_mbar, " mbar is negative"));
  if (!(temperature_c > -273.0))
    throw Error(Format("solar position: temperature ", temperature_c, " C is at or below -273 C"));
  const std::string invalid = CheckUtcTime(time);
  if (!invalid.empty()) throw Error("solar position: invalid UTC time: " + invalid);

  // PSA (Blanco-Muriel et al. 2001). n: days since J2000.0 (JD 2451545.0), UT.
  const double n = JulianDate(time) - 2451545.0;
  const double decimal_hours = time.hour + (time.minute + time.second / 60.0) / 60.0;

  // Ecliptic coordinates, radians: Ω (ascending node of the Moon's orbit, for nutation), mean
  // longitude L, mean anomaly g, ecliptic longitude λ, obliquity ε.
  const double omega = 2.1429 - 0.0010394594 * n;
  const double mean_longitude = 4.8950630 + 0.017202791698 * n;
  const double mean_anomaly = 6.2400600 + 0.0172019699 * n;
  const double ecliptic_longitude = mean_longitude + 0.03341607 * std::sin(mean_anomaly) +
                                    0.00034894 * std::sin(2.0 * mean_anomaly) - 0.0001134 -
                                    0.0000203 * std::sin(omega);
  const double obliquity = 0.4090928 - 6.2140e-9 * n + 0.0000396 * std::cos(omega);

  // Celestial coordinates: right ascension α and declination δ.
  const double sin_longitude = std::sin(ecliptic_longitude);
  const double right_ascension =
      std::atan2(std::cos(obliquity) * sin_longitude, std::cos(ecliptic_longitude));
  const double declination = std::asin(std::sin(obliquity) * sin_longitude);

  // Local coordinates: Greenwich mean sidereal time (hours) → local hour angle ω.
  const double gmst_hours = 6.6974243242 + 0.0657098283 * n + decimal_hours;
  const double hour_angle = (gmst_hours * 15.0 + longitude_deg) * kRadiansPerDegree - right_ascension;
  const double latitude = latitude_deg * kRadiansPerDegree;
  const double cos_latitude = std::cos(latitude), sin_latitude = std::sin(latitude);
  const double cos_hour_angle = std::cos(hour_angle);
  double zenith = std::acos(
      std::clamp(cos_latitude * cos_hour_angle * std::cos(declination) + std::sin(declination) * sin_latitude,
                 -1.0, 1.0));
  double azimuth =
      std::atan2(-std::sin(hour_angle), std::tan(declination) * cos_latitude - sin_latitude * cos_hour_angle);
  if (azimuth < 0.0) azimuth += 2.0 * kPi;
  // Parallax: the observer is on the Earth's surface, not at its centre.
  constexpr double kEarthMeanRadiusKm = 6371.01, kAstronomicalUnitKm = 149597890.0;
  zenith += kEarthMeanRadiusKm / kAstronomicalUnitKm * std::sin(zenith);

  // Refraction as in SPA (Reda & Andreas 2004), e₀ the geometric elevation in degrees:
  // Δe = (P/1010)·(283/(273+T))·1.02 / (60·tan(e₀ + 10.3/(e₀ + 5.11))). Over the range where it is
  // applied e₀ + 5.11 ≥ 4.27 and the tangent's argument ≥ 1.57°, so both divisions are safe.
  const double geometric_elevation = 90.0 - zenith / kRadiansPerDegree;
  double refraction = 0.0;
  constexpr double kSunRadiusDeg = 0.26667, kHorizonRefractionDeg = 0.5667;
  if (geometric_elevation >= -(kSunRadiusDeg + kHorizonRefractionDeg)) {
    const double argument = (geometric_elevation + 10.3 / (geometric_elevation + 5.11)) * kRadiansPerDegree;
    refraction =
        pressure_mbar / 1010.0 * 283.0 / (273.0 + temperature_c) * 1.02 / (60.0 * std::tan(argument));
  }

  SolarPosition position;
  position.elevation_deg = geometric_elevation + refraction;
  position.zenith_deg = 90.0 - position.elevation_deg;
  position.azimuth_deg = azimuth / kRadiansPerDegree;
  if (position.azimuth_deg >= 360.0) position.azimuth_deg -= 360.0;
  return position;
}

SolarPosition ComputeSolarPosition(double latitude_deg, double longitude_deg, const std::string& iso_time,
                                   double pressure_mbar, double temperature_c) {
  return ComputeSolarPosition(latitude_deg, longitude_deg, ParseIso8601(iso_time), pressure_mbar,
                              temperature_c);
}

Eigen::Vector3d SunDirectionFromPosition(const SolarPosition& position, const Eigen::Vector3d& up,
                                         const Eigen::Vector3d& north) {
  CheckFinite(position.zenith_deg, "zenith");
  CheckFinite(position.azimuth_deg, "azimuth");
  const double up_norm = up.norm(), north_norm = north.norm();
  if (!std::isfinite(up_norm) || !(up_norm > 0.0))
    throw Error("sun direction: up must be a finite non-zero vector");
  if (!std::isfinite(north_norm) || !(north_norm > 0.0))
    throw Error("sun direction: north must be a finite non-zero vector");
  const Eigen::Vector3d u = up / up_norm;
  const Eigen::Vector3d horizontal_north = north - north.dot(u) * u;
  const double horizontal_norm = horizontal_north.norm();
  if (!(horizontal_norm > 1e-9 * north_norm))
    throw Error("sun direction: north is parallel to up; it needs a horizontal component");
  const Eigen::Vector3d n = horizontal_north / horizontal_norm;
  const Eigen::Vector3d east = n.cross(u);  // up = +Z, north = +Y → east = +X
  const double zenith = position.zenith_deg * kRadiansPerDegree;
  const double azimuth = position.azimuth_deg * kRadiansPerDegree;
  return std::sin(zenith) * (std::cos(azimuth) * n + std::sin(azimuth) * east) + std::cos(zenith) * u;
}

}  // namespace sunshift
