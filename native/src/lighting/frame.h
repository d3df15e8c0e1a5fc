// The local frame of the sky, world_from_local with z = up: the environment map's lat-long
// parameterisation and the atmosphere model's observer frame.
#pragma once

#include <Eigen/Core>
#include <cmath>

namespace sunshift {

// Columns x, y, z of a right-handed frame with z = `up_unit` (unit length, not checked here):
// x is world X projected on the horizon, or world Y when up is within ~25° of X.
inline Eigen::Matrix3d FrameWithUp(const Eigen::Vector3d& up_unit) {
  const Eigen::Vector3d reference = std::abs(up_unit.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d x = (reference - reference.dot(up_unit) * up_unit).normalized();
  Eigen::Matrix3d frame;
  frame.col(0) = x;
  frame.col(1) = up_unit.cross(x);
  frame.col(2) = up_unit;
  return frame;
}

}  // namespace sunshift
