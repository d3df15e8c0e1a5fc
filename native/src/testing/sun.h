// Test helper: sun directions from angles, in the scene frame (z up), the relight tests' one
// convention.
#pragma once

#include <Eigen/Core>
#include <cmath>

namespace sunshift::testing {

constexpr double kPi = 3.14159265358979323846;

// The unit direction towards a sun elevation_deg above the z = 0 horizon at compass azimuth
// azimuth_deg, clockwise from +y towards +x (as DefaultRelitTag counts it).
inline Eigen::Vector3d Sun(double elevation_deg, double azimuth_deg) {
  const double e = elevation_deg * kPi / 180.0, a = azimuth_deg * kPi / 180.0;
  return {std::cos(e) * std::sin(a), std::cos(e) * std::cos(a), std::sin(e)};
}

}  // namespace sunshift::testing
