#include "geometry/camera.h"

#include <cmath>

#include "core/error.h"

namespace sunshift {
namespace {

struct ModelInfo {
  CameraModel model;
  const char* name;
  int param_count;
};

// Parameter orders are COLMAP's (src/colmap/sensor/models.h).
constexpr ModelInfo kModels[] = {
    {CameraModel::kSimplePinhole, "SIMPLE_PINHOLE", 3},  // f, cx, cy
    {CameraModel::kPinhole, "PINHOLE", 4},               // fx, fy, cx, cy
    {CameraModel::kSimpleRadial, "SIMPLE_RADIAL", 4},    // f, cx, cy, k
    {CameraModel::kRadial, "RADIAL", 5},                 // f, cx, cy, k1, k2
    {CameraModel::kOpenCV, "OPENCV", 8},                 // fx, fy, cx, cy, k1, k2, p1, p2
};

const ModelInfo& Info(CameraModel model) {
  for (const ModelInfo& info : kModels)
    if (info.model == model) return info;
  throw InternalError("unknown camera model enum");
}

bool HasSingleFocal(CameraModel model) {
  return model == CameraModel::kSimplePinhole || model == CameraModel::kSimpleRadial ||
         model == CameraModel::kRadial;
}

}  // namespace

CameraModel CameraModelFromName(const std::string& name) {
  for (const ModelInfo& info : kModels)
    if (name == info.name) return info.model;
  throw Error(Format("unsupported camera model '", name,
                     "' (expected SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL or OPENCV)"));
}

std::string CameraModelName(CameraModel model) { return Info(model).name; }
int CameraModelParamCount(CameraModel model) { return Info(model).param_count; }

Camera::Camera(CameraModel model, int width, int height, std::vector<double> params,
               const Eigen::Quaterniond& camera_from_world_rotation,
               const Eigen::Vector3d& camera_from_world_translation, const std::string& context)
    : model_(model), width_(width), height_(height), params_(std::move(params)) {
  if (width <= 0 || height <= 0)
    throw Error(Format(context, ": image size must be positive, got ", width, "x", height));
  const int expected = CameraModelParamCount(model);
  if (static_cast<int>(params_.size()) != expected)
    throw Error(Format(context, ": ", CameraModelName(model), " needs ", expected,
                       " parameters, got ", params_.size()));
  for (double p : params_)
    if (!std::isfinite(p)) throw Error(Format(context, ": camera parameter is not finite"));
  if (!(focal_x() > 0.0) || !(focal_y() > 0.0))
    throw Error(Format(context, ": focal length must be positive, got ", focal_x(),
                       HasSingleFocal(model) ? "" : Format(", ", focal_y())));
  const double qnorm = camera_from_world_rotation.norm();
  if (!std::isfinite(qnorm) || qnorm < 1e-8)
    throw Error(Format(context, ": rotation quaternion is zero or not finite"));
  if (!camera_from_world_translation.allFinite())
    throw Error(Format(context, ": translation is not finite"));
  rotation_ = camera_from_world_rotation.normalized().toRotationMatrix();
  translation_ = camera_from_world_translation;
}

double Camera::focal_x() const { return params_[0]; }
double Camera::focal_y() const { return HasSingleFocal(model_) ? params_[0] : params_[1]; }

Eigen::Vector2d Camera::principal_point() const {
  const int i = HasSingleFocal(model_) ? 1 : 2;
  return {params_[i], params_[i + 1]};
}

Eigen::Vector2d Camera::Distort(const Eigen::Vector2d& p) const {
  const double u = p.x(), v = p.y();
  const double r2 = u * u + v * v;
  switch (model_) {
    case CameraModel::kSimplePinhole:
    case CameraModel::kPinhole:
      return p;
    case CameraModel::kSimpleRadial: {
      const double radial = params_[3] * r2;
      return {u + u * radial, v + v * radial};
    }
    case CameraModel::kRadial: {
      const double radial = params_[3] * r2 + params_[4] * r2 * r2;
      return {u + u * radial, v + v * radial};
    }
    case CameraModel::kOpenCV: {
      const double k1 = params_[4], k2 = params_[5], p1 = params_[6], p2 = params_[7];
      const double radial = k1 * r2 + k2 * r2 * r2;
      const double uv = u * v;
      return {u + u * radial + 2.0 * p1 * uv + p2 * (r2 + 2.0 * u * u),
              v + v * radial + 2.0 * p2 * uv + p1 * (r2 + 2.0 * v * v)};
    }
  }
  throw InternalError("unknown camera model enum");
}

std::optional<Eigen::Vector2d> Camera::Undistort(const Eigen::Vector2d& distorted) const {
  if (model_ == CameraModel::kSimplePinhole || model_ == CameraModel::kPinhole) return distorted;
  // Newton's method on f(x) = Distort(x) - distorted, Jacobian by central differences.
  constexpr int kMaxIterations = 100;
  constexpr double kStepTolerance = 1e-12;
  Eigen::Vector2d x = distorted;
  for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
    const double h = 1e-7 * std::max(1.0, x.norm());
    Eigen::Matrix2d jacobian;
    for (int k = 0; k < 2; ++k) {
      Eigen::Vector2d dx = Eigen::Vector2d::Zero();
      dx[k] = h;
      jacobian.col(k) = (Distort(x + dx) - Distort(x - dx)) / (2.0 * h);
    }
    const double det = jacobian.determinant();
    if (!std::isfinite(det) || std::abs(det) < 1e-12) return std::nullopt;  // fold of the lens
    const Eigen::Vector2d step = jacobian.inverse() * (Distort(x) - distorted);
    x -= step;
    if (!x.allFinite()) return std::nullopt;
    if (step.norm() < kStepTolerance * std::max(1.0, x.norm())) {
      // Converged. Reject roots past the fold of the radial polynomial: there the lens maps
      // points to the opposite side of the axis, or the map is locally orientation-reversing.
      if ((Distort(x) - distorted).norm() > 1e-9 * std::max(1.0, distorted.norm()) ||
          x.dot(distorted) < 0.0 || det <= 0.0)
        return std::nullopt;
      return x;
    }
  }
  return std::nullopt;
}

std::optional<Eigen::Vector2d> Camera::ImageFromCamera(const Eigen::Vector3d& point_camera) const {
  if (!(point_camera.z() > 1e-9)) return std::nullopt;
  const Eigen::Vector2d normalized = point_camera.head<2>() / point_camera.z();
  const Eigen::Vector2d d = Distort(normalized);
  const Eigen::Vector2d c = principal_point();
  return Eigen::Vector2d(focal_x() * d.x() + c.x(), focal_y() * d.y() + c.y());
}

std::optional<Eigen::Vector2d> Camera::ImageFromWorld(const Eigen::Vector3d& point_world) const {
  return ImageFromCamera(rotation_ * point_world + translation_);
}

std::optional<Eigen::Vector3d> Camera::CameraRayFromImage(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d c = principal_point();
  const Eigen::Vector2d distorted((pixel.x() - c.x()) / focal_x(), (pixel.y() - c.y()) / focal_y());
  const std::optional<Eigen::Vector2d> undistorted = Undistort(distorted);
  if (!undistorted) return std::nullopt;
  return Eigen::Vector3d(undistorted->x(), undistorted->y(), 1.0).normalized();
}

std::optional<Eigen::Vector3d> Camera::WorldRayFromImage(const Eigen::Vector2d& pixel) const {
  const std::optional<Eigen::Vector3d> ray = CameraRayFromImage(pixel);
  if (!ray) return std::nullopt;
  return rotation_.transpose() * *ray;
}

}  // namespace sunshift
