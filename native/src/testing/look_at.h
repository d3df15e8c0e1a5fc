// Test helper: a pinhole camera looking from one point at another, the tests' one convention.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "geometry/camera.h"

namespace sunshift::testing {

// A pinhole camera at `eye` looking at `target`, world +Z up (COLMAP frame: x right, y down),
// focal length f px, principal point at the image centre.
inline Camera LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, int w, int h, double f) {
  const Eigen::Vector3d z = (target - eye).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d r;
  r.row(0) = x.transpose();
  r.row(1) = y.transpose();
  r.row(2) = z.transpose();
  return Camera(CameraModel::kPinhole, w, h, {f, f, w / 2.0, h / 2.0}, Eigen::Quaterniond(r), -r * eye);
}

}  // namespace sunshift::testing
