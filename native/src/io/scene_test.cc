#include "io/scene.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "io/image_io.h"
#include "testing/temp_dir.h"

namespace sunshift {
namespace {

constexpr const char* kProxy =
    "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
    "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
    "-5 -5 0\n5 -5 0\n5 5 0\n-5 5 0\n3 0 1 2\n3 0 2 3\n";

// A camera 5 m above the origin looking straight down (COLMAP: R = diag(1, -1, -1), t = -R c).
void WriteScene(const testing::TempDir& dir, const std::string& sun_json, int image_width = 16) {
  dir.Write("scene/scene.json", R"({"format": "sunshift-scene/1", "images": "images", "colmap": "sparse",
      "proxy": "proxy.ply", "up": [0, 0, 1], "color_space": "linear", "sun": )" + sun_json + "}");
  dir.Write("scene/proxy.ply", kProxy);
  dir.Write("scene/sparse/cameras.txt", "1 PINHOLE 16 12 10 10 8 6\n");
  dir.Write("scene/sparse/images.txt", "1 0 1 0 0 0 0 5 1 top.exr\n\n");
  WriteImage(dir.File("scene/images/top.exr"), Image(image_width, 12, 3, 0.5f));
}

TEST(Scene, LoadsAFolder) {
  testing::TempDir dir;
  WriteScene(dir, R"({"direction": [0, 1, 1]})");
  const Scene scene = LoadScene(dir.File("scene"));
  ASSERT_EQ(scene.views.size(), 1u);
  EXPECT_EQ(scene.views[0].name, "top");
  EXPECT_EQ(scene.views[0].image.rgb.width(), 16);
  EXPECT_LT((scene.sun_direction - Eigen::Vector3d(0, 1, 1).normalized()).norm(), 1e-12);
  EXPECT_EQ(scene.proxy.triangle_count(), 2u);
  EXPECT_FALSE(scene.gt_path);
  const auto centre = scene.views[0].camera.ImageFromWorld({0, 0, 0});
  ASSERT_TRUE(centre);
  EXPECT_LT((*centre - Eigen::Vector2d(8, 6)).norm(), 1e-12);
}

TEST(Scene, SunFromLatitudeLongitudeTime) {
  // The SPA report's test case: zenith 50.11° (refraction included), azimuth 194.34° east of north;
  // with north = +Y and up = +Z, east is +X.
  testing::TempDir dir;
  WriteScene(dir, R"({"latitude": 39.742476, "longitude": -105.1786, "time": "2003-10-17T12:30:30-07:00"})");
  const Scene scene = LoadScene(dir.File("scene"));
  const double zenith = std::acos(scene.sun_direction.z()) * 180.0 / M_PI;
  const double azimuth = std::atan2(scene.sun_direction.x(), scene.sun_direction.y()) * 180.0 / M_PI + 360.0;
  EXPECT_NEAR(zenith, 50.11162, 0.02);
  EXPECT_NEAR(azimuth, 194.34024, 0.02);
}

TEST(Scene, SunFromTwoPoints) {
  testing::TempDir dir;
  WriteScene(dir, R"({"shadow_point": [1, 0, 0], "caster_point": [1, 3, 4]})");
  const Scene scene = LoadScene(dir.File("scene"));
  EXPECT_LT((scene.sun_direction - Eigen::Vector3d(0, 0.6, 0.8)).norm(), 1e-12);
}

std::string ErrorOf(const std::string& sun_json, int image_width = 16) {
  testing::TempDir dir;
  WriteScene(dir, sun_json, image_width);
  try {
    LoadScene(dir.File("scene"));
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST(Scene, BadSunsAreErrors) {
  EXPECT_NE(ErrorOf(R"({"direction": [0, 0, 0]})").find("sun direction is zero"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"direction": [0, 1, -0.2]})").find("below the horizon"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"direction": [0, 1]})").find("'direction' must be an array of 3 numbers"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"shadow_point": [0, 0, 0]})").find("missing field 'caster_point'"), std::string::npos);
  EXPECT_NE(ErrorOf(R"("up")").find("'sun' must be an object"), std::string::npos);
  // Local midnight in Golden, Colorado: the sun is below the horizon.
  EXPECT_NE(ErrorOf(R"({"latitude": 39.742476, "longitude": -105.1786, "time": "2003-10-17T00:30:30-07:00"})").find("below the horizon"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"latitude": 39.7, "longitude": -105.2, "time": "2003-10-17T12:30:30"})").find("2003-10-17T12:30:30"), std::string::npos);
}

TEST(Scene, ImageSizeMustMatchCamera) {
  EXPECT_NE(ErrorOf(R"({"direction": [0, 1, 1]})", 20).find("top.exr: image is 20x12 but its camera is 16x12"), std::string::npos);
}

TEST(Scene, BadJsonIsAnError) {
  testing::TempDir dir;
  WriteScene(dir, R"({"direction": [0, 1, 1]})");
  dir.Write("scene/scene.json", "{\"format\": \"sunshift-scene/1\", ");
  EXPECT_THROW(LoadScene(dir.File("scene")), Error);
  dir.Write("scene/scene.json", R"({"format": "sunshift-scene/2", "proxy": "proxy.ply", "sun": {"direction": [0,0,1]}})");
  try {
    LoadScene(dir.File("scene"));
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("format is 'sunshift-scene/2'"), std::string::npos);
  }
  dir.Write("scene/scene.json", R"({"format": "sunshift-scene/1", "proxy": 3, "sun": {"direction": [0,0,1]}})");
  try {
    LoadScene(dir.File("scene"));
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("scene.json: field 'proxy' must be a string"), std::string::npos);
  }
  EXPECT_THROW(LoadScene(dir.File("nothing here")), Error);
  // A number that overflows a double is nlohmann's out_of_range, not a parse_error: still bad input.
  dir.Write("scene/scene.json", R"({"format": "sunshift-scene/1", "proxy": "p.ply", "sun": {"direction": [0,0,1e999]}})");
  try {
    LoadScene(dir.File("scene"));
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("scene.json: invalid JSON: "), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace sunshift
