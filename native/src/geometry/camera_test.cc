#include "geometry/camera.h"

#include <gtest/gtest.h>

#include <random>

#include "core/error.h"

namespace sunshift {
namespace {

Camera MakeCamera(CameraModel model) {
  const Eigen::Quaterniond q = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()));
  const Eigen::Vector3d t(0.5, -0.2, 4.0);
  switch (model) {
    case CameraModel::kSimplePinhole: return Camera(model, 640, 480, {500, 320, 240}, q, t);
    case CameraModel::kPinhole: return Camera(model, 640, 480, {500, 480, 321, 239}, q, t);
    case CameraModel::kSimpleRadial: return Camera(model, 640, 480, {500, 320, 240, -0.08}, q, t);
    case CameraModel::kRadial: return Camera(model, 640, 480, {500, 320, 240, -0.1, 0.02}, q, t);
    case CameraModel::kOpenCV:
      return Camera(model, 640, 480, {500, 490, 318, 242, -0.1, 0.02, 0.001, -0.002}, q, t);
  }
  throw std::logic_error("model");
}

class CameraModelTest : public ::testing::TestWithParam<CameraModel> {};

TEST_P(CameraModelTest, PixelRayPixelRoundTrip) {
  const Camera camera = MakeCamera(GetParam());
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> px(0.0, 640.0), py(0.0, 480.0), depth(0.5, 50.0);
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector2d pixel(px(rng), py(rng));
    const auto ray = camera.WorldRayFromImage(pixel);
    ASSERT_TRUE(ray) << "pixel " << pixel.transpose();
    EXPECT_NEAR(ray->norm(), 1.0, 1e-12);
    const Eigen::Vector3d point = camera.center_world() + depth(rng) * *ray;
    const auto back = camera.ImageFromWorld(point);
    ASSERT_TRUE(back);
    EXPECT_LT((*back - pixel).norm(), 1e-6) << CameraModelName(GetParam());
  }
}

TEST_P(CameraModelTest, DistortUndistortRoundTrip) {
  const Camera camera = MakeCamera(GetParam());
  for (double u = -0.6; u <= 0.6; u += 0.1)
    for (double v = -0.45; v <= 0.45; v += 0.1) {
      const Eigen::Vector2d p(u, v);
      const auto undistorted = camera.Undistort(camera.Distort(p));
      ASSERT_TRUE(undistorted);
      EXPECT_LT((*undistorted - p).norm(), 1e-10);
    }
}

INSTANTIATE_TEST_SUITE_P(AllModels, CameraModelTest,
                         ::testing::Values(CameraModel::kSimplePinhole, CameraModel::kPinhole,
                                           CameraModel::kSimpleRadial, CameraModel::kRadial,
                                           CameraModel::kOpenCV));

TEST(Camera, PinholeProjectsAnalytically) {
  // Identity pose: x = f X / Z + cx.
  const Camera camera(CameraModel::kPinhole, 100, 80, {50, 60, 50, 40});
  const auto p = camera.ImageFromWorld({1.0, -2.0, 4.0});
  ASSERT_TRUE(p);
  EXPECT_DOUBLE_EQ(p->x(), 50 * 0.25 + 50);
  EXPECT_DOUBLE_EQ(p->y(), 60 * -0.5 + 40);
  EXPECT_FALSE(camera.ImageFromWorld({0.0, 0.0, -1.0}));  // behind the camera
}

TEST(Camera, PoseMatchesColmapConvention) {
  // A camera at world (0, 0, 5) looking down -Z: R = diag(1, -1, -1), t = -R c.
  const Eigen::Matrix3d r = Eigen::Vector3d(1, -1, -1).asDiagonal();
  const Eigen::Vector3d c(0, 0, 5);
  const Camera camera(CameraModel::kSimplePinhole, 64, 64, {32, 32, 32}, Eigen::Quaterniond(r), -r * c);
  EXPECT_LT((camera.center_world() - c).norm(), 1e-12);
  const auto p = camera.ImageFromWorld({0, 0, 0});
  ASSERT_TRUE(p);
  EXPECT_LT((*p - Eigen::Vector2d(32, 32)).norm(), 1e-12);
}

TEST(Camera, RejectsBadIntrinsics) {
  EXPECT_THROW(Camera(CameraModel::kPinhole, 10, 10, {0, 1, 5, 5}), Error);
  EXPECT_THROW(Camera(CameraModel::kSimplePinhole, 10, 10, {-3, 5, 5}), Error);
  EXPECT_THROW(Camera(CameraModel::kPinhole, 10, 10, {1, 1, 5}), Error);
  EXPECT_THROW(Camera(CameraModel::kPinhole, 0, 10, {1, 1, 5, 5}), Error);
  EXPECT_THROW(Camera(CameraModel::kPinhole, 10, 10, {NAN, 1, 5, 5}), Error);
  EXPECT_THROW(CameraModelFromName("FISHEYE"), Error);
  try {
    Camera(CameraModel::kPinhole, 10, 10, {0, 1, 5, 5}, Eigen::Quaterniond::Identity(),
           Eigen::Vector3d::Zero(), "cameras.txt:3");
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cameras.txt:3: focal length must be positive"), std::string::npos)
        << e.what();
  }
}

TEST(Camera, UndistortFailsOutsideInvertibleRegion) {
  // Strong barrel distortion folds over at r^2 = 1/(3|k|): far beyond it there is no inverse.
  const Camera camera(CameraModel::kSimpleRadial, 100, 100, {50, 50, 50, -0.5});
  EXPECT_FALSE(camera.Undistort({5.0, 5.0}));
}

}  // namespace
}  // namespace sunshift
