#include "io/colmap.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "testing/temp_dir.h"

namespace sunshift {
namespace {

constexpr const char* kCameras =
    "# Camera list with one line of data per camera:\n"
    "1 PINHOLE 320 240 300 301 160 120\n"
    "2 OPENCV 640 480 500 500 320 240 -0.1 0.01 0.001 0.002\n";

constexpr const char* kImages =
    "# Image list with two lines of data per image:\n"
    "1 1 0 0 0 0.5 0.25 2 1 view_000.exr\n"
    "\n"
    "2 0.7071067811865476 0 0.7071067811865476 0 0 0 3 2 vue d'été.png\n"
    "100 200 -1\n";

TEST(Colmap, ParsesFixture) {
  testing::TempDir dir;
  dir.Write("sparse/cameras.txt", kCameras);
  dir.Write("sparse/images.txt", kImages);
  const std::vector<ColmapImage> images = ReadColmapText(dir.File("sparse"));
  ASSERT_EQ(images.size(), 2u);
  EXPECT_EQ(images[0].name, "view_000.exr");
  EXPECT_EQ(images[0].camera.model(), CameraModel::kPinhole);
  EXPECT_DOUBLE_EQ(images[0].camera.focal_y(), 301);
  EXPECT_LT((images[0].camera.camera_from_world_translation() - Eigen::Vector3d(0.5, 0.25, 2)).norm(), 1e-15);
  EXPECT_EQ(images[1].name, "vue d'été.png");  // spaces and non-ASCII survive
  EXPECT_EQ(images[1].camera.model(), CameraModel::kOpenCV);
  EXPECT_EQ(images[1].camera.width(), 640);
  // 90 degrees about y: world +x maps to camera -z.
  const Eigen::Vector3d x_cam = images[1].camera.camera_from_world_rotation() * Eigen::Vector3d::UnitX();
  EXPECT_LT((x_cam - Eigen::Vector3d(0, 0, -1)).norm(), 1e-12);
}

TEST(Colmap, RoundTripsThroughWriter) {
  testing::TempDir dir;
  dir.Write("a/cameras.txt", kCameras);
  dir.Write("a/images.txt", kImages);
  const std::vector<ColmapImage> images = ReadColmapText(dir.File("a"));
  WriteColmapText(dir.File("b"), images);
  const std::vector<ColmapImage> again = ReadColmapText(dir.File("b"));
  ASSERT_EQ(again.size(), images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    EXPECT_EQ(again[i].name, images[i].name);
    EXPECT_EQ(again[i].camera.params(), images[i].camera.params());
    EXPECT_LT((again[i].camera.camera_from_world_rotation() - images[i].camera.camera_from_world_rotation()).norm(), 1e-15);
  }
}

std::string ErrorOf(const std::string& cameras, const std::string& images) {
  testing::TempDir dir;
  dir.Write("s/cameras.txt", cameras);
  dir.Write("s/images.txt", images);
  try {
    ReadColmapText(dir.File("s"));
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST(Colmap, ErrorsNameFileLineAndProblem) {
  const std::string good_images = "1 1 0 0 0 0 0 0 1 a.png\n\n";
  EXPECT_NE(ErrorOf("1 PINHOLE 10 10 0 5 5 5\n", good_images).find("cameras.txt:1: focal length must be positive"), std::string::npos);
  EXPECT_NE(ErrorOf("# c\n1 PINHOLE 10 10 -4 5 5 5\n", good_images).find("cameras.txt:2:"), std::string::npos);
  EXPECT_NE(ErrorOf("1 FISHEYE 10 10 1 5 5\n", good_images).find("unsupported camera model 'FISHEYE'"), std::string::npos);
  EXPECT_NE(ErrorOf("1 PINHOLE 10 10 1 1 5\n", good_images).find("needs 4 parameters, got 3"), std::string::npos);
  EXPECT_NE(ErrorOf("1 PINHOLE 10 10 1 1 5 5\n", "1 1 0 0 0 0 0 0 7 a.png\n\n").find("images.txt:1: image 'a.png' refers to camera 7"), std::string::npos);
  EXPECT_NE(ErrorOf("1 PINHOLE 10 10 1 1 5 5\n", "1 1 0 0 0 0 0 0 1 a.png\n\n2 1 0 0 0 0 0 0 1 a.png\n\n").find("images.txt:3: duplicate image name 'a.png'"), std::string::npos);
  EXPECT_NE(ErrorOf("1 PINHOLE 10 10 1 1 5 5\n", "1 1 0 0 zero 0 0 0 1 a.png\n\n").find("images.txt:1: expected QZ, got 'zero'"), std::string::npos);
  EXPECT_NE(ErrorOf("1 PINHOLE 10 10 1 1 5 5\n", "1 0 0 0 0 0 0 0 1 a.png\n\n").find("quaternion is zero"), std::string::npos);
  EXPECT_NE(ErrorOf("1 PINHOLE 10 10 1 1 5 5\n", "# nothing\n").find("no images"), std::string::npos);
  EXPECT_NE(ErrorOf("1 PINHOLE 10 10 1 1 5 5\n", "1 1 0 0 0 0 0\n").find("expected IMAGE_ID"), std::string::npos);
}

TEST(Colmap, MissingFolderIsAnError) {
  EXPECT_THROW(ReadColmapText("/nonexistent/sparse"), Error);
}

}  // namespace
}  // namespace sunshift
