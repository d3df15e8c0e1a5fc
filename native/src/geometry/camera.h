// Pinhole cameras with the COLMAP lens models, and the world <-> camera <-> image maps.
//
// Conventions (COLMAP's, which Sunshift uses everywhere; Blender's differ and are converted in
// blender_addon/sunshift/colmap_blender.py only):
//   - camera frame: x right, y down, z forward (the camera looks down +z);
//   - image frame: pixel coordinates in pixels, origin at the top-left image corner, so the centre
//     of pixel (i, j) is (i + 0.5, j + 0.5);
//   - pose: x_camera = R * x_world + t, with R from the unit quaternion (QW, QX, QY, QZ).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <vector>

namespace sunshift {

enum class CameraModel { kSimplePinhole, kPinhole, kSimpleRadial, kRadial, kOpenCV };

// "PINHOLE" -> kPinhole; throws Error naming the value for an unknown or unsupported model.
CameraModel CameraModelFromName(const std::string& name);
std::string CameraModelName(CameraModel model);
// Number of parameters COLMAP stores for the model (e.g. 4 for PINHOLE: fx fy cx cy).
int CameraModelParamCount(CameraModel model);

class Camera {
 public:
  // Validates everything (positive size and focal lengths, finite parameters, unit-able
  // quaternion) and throws Error with a message prefixed by `context` (e.g. "cameras.txt:4").
  Camera(CameraModel model, int width, int height, std::vector<double> params,
         const Eigen::Quaterniond& camera_from_world_rotation = Eigen::Quaterniond::Identity(),
         const Eigen::Vector3d& camera_from_world_translation = Eigen::Vector3d::Zero(),
         const std::string& context = "camera");

  CameraModel model() const { return model_; }
  int width() const { return width_; }
  int height() const { return height_; }
  const std::vector<double>& params() const { return params_; }
  double focal_x() const;
  double focal_y() const;
  Eigen::Vector2d principal_point() const;

  Eigen::Matrix3d camera_from_world_rotation() const { return rotation_; }
  Eigen::Quaterniond camera_from_world_quaternion() const { return Eigen::Quaterniond(rotation_); }
  Eigen::Vector3d camera_from_world_translation() const { return translation_; }
  // Camera centre in world coordinates: -R^T t.
  Eigen::Vector3d center_world() const { return -rotation_.transpose() * translation_; }

  // Lens distortion on normalised image-plane coordinates (x/z, y/z).
  Eigen::Vector2d Distort(const Eigen::Vector2d& undistorted) const;
  // Inverse of Distort by Newton's method (tolerance 1e-12 on the step, at most 100 iterations);
  // nullopt where it does not converge (outside the region where the lens model is invertible).
  std::optional<Eigen::Vector2d> Undistort(const Eigen::Vector2d& distorted) const;

  // Camera-frame point -> pixel; nullopt behind the camera (z <= 1e-9).
  std::optional<Eigen::Vector2d> ImageFromCamera(const Eigen::Vector3d& point_camera) const;
  std::optional<Eigen::Vector2d> ImageFromWorld(const Eigen::Vector3d& point_world) const;
  // Pixel -> unit ray direction in the camera frame (z > 0); nullopt where undistortion fails.
  std::optional<Eigen::Vector3d> CameraRayFromImage(const Eigen::Vector2d& pixel) const;
  std::optional<Eigen::Vector3d> WorldRayFromImage(const Eigen::Vector2d& pixel) const;

 private:
  CameraModel model_;
  int width_;
  int height_;
  std::vector<double> params_;
  Eigen::Matrix3d rotation_;
  Eigen::Vector3d translation_;
};

}  // namespace sunshift
