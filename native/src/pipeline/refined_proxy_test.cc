#include "pipeline/refined_proxy.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/error.h"
#include "io/mesh_io.h"
#include "testing/sphere_photos.h"
#include "testing/temp_dir.h"

namespace sunshift {
namespace {

Scene SphereScene(double proxy_radius) {
  Scene scene;
  scene.root = "sphere";
  scene.views = testing::Photos(testing::Sphere(1.0), 6);
  scene.proxy = testing::Sphere(proxy_radius);
  scene.proxy_path = "sphere/proxy.ply";
  return scene;
}

void WriteLighting(const testing::TempDir& dir, const nlohmann::json& record) {
  dir.Write("lighting.json", nlohmann::json{{"proxy_refine", record}}.dump());
}

TEST(RefinedProxy, OffLeavesTheSceneAndWritesNothing) {
  const testing::TempDir dir;
  Scene scene = SphereScene(1.05);
  const Mesh before = scene.proxy;
  EXPECT_EQ(RefineSceneProxy(&scene, {}, dir.File("")), (nlohmann::json{{"ran", false}}));
  EXPECT_EQ(scene.proxy.vertices, before.vertices);
  EXPECT_FALSE(std::filesystem::exists(dir.File(kRefinedProxyFile)));
  // No lighting.json, or one without the record, or {"ran": false}: untouched.
  UseRecordedProxy(&scene, dir.File(""));
  dir.Write("lighting.json", "{}");
  UseRecordedProxy(&scene, dir.File(""));
  WriteLighting(dir, {{"ran", false}});
  UseRecordedProxy(&scene, dir.File(""));
  EXPECT_EQ(scene.proxy.vertices, before.vertices);
}

TEST(RefinedProxy, RelightAndEvalReadBackTheMeshDecomposeUsed) {
  const testing::TempDir dir;
  Scene scene = SphereScene(1.05);
  const Mesh input = scene.proxy;
  ProxyRefineOptions options;
  options.enabled = true;
  const nlohmann::json record = RefineSceneProxy(&scene, options, dir.File(""));
  ASSERT_TRUE(record["ran"].get<bool>());
  EXPECT_GT(record["moved_vertices"].get<size_t>(), 100u);
  EXPECT_EQ(record["rounds"].size(), 3u);
  EXPECT_NE(scene.proxy.vertices, input.vertices);
  EXPECT_EQ(ReadMesh(dir.File(kRefinedProxyFile)).vertices, scene.proxy.vertices);
  WriteLighting(dir, record);

  Scene later = SphereScene(1.05);  // relight / eval load the scene's own proxy again
  UseRecordedProxy(&later, dir.File(""));
  EXPECT_EQ(later.proxy.vertices, scene.proxy.vertices);
  EXPECT_EQ(later.proxy.triangles, input.triangles);

  // Another input proxy than the one refined: an error naming lighting.json, not a silent mix.
  Scene other = SphereScene(1.06);
  try {
    UseRecordedProxy(&other, dir.File(""));
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("lighting.json"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("another mesh"), std::string::npos) << e.what();
  }
  // A refined file that does not match its record, a missing file, a malformed record.
  nlohmann::json tampered = record;
  tampered["refined_fingerprint"] = "0";
  WriteLighting(dir, tampered);
  Scene again = SphereScene(1.05);
  EXPECT_THROW(UseRecordedProxy(&again, dir.File("")), Error);
  WriteLighting(dir, {{"ran", "yes"}});
  EXPECT_THROW(UseRecordedProxy(&again, dir.File("")), Error);
  WriteLighting(dir, record);
  std::filesystem::remove(dir.File(kRefinedProxyFile));
  EXPECT_THROW(UseRecordedProxy(&again, dir.File("")), Error);
  dir.Write("lighting.json", "{not json");
  EXPECT_THROW(UseRecordedProxy(&again, dir.File("")), Error);
  EXPECT_EQ(again.proxy.vertices, input.vertices);
}

// The camera-ray evidence (session 9, integrator): one pixel's segment becomes subpixel² rays from
// the same camera centre across the pixel's footprint at its end, each weighted weight × the
// segment's; segments without a view, without weight or without length are dropped.
TEST(CarveCameraRays, SubraysSpanThePixelFootprintAndCarryTheWeight) {
  const Scene scene = SphereScene(1.05);
  const Camera& camera = scene.views[0].camera;
  const Eigen::Vector3d from = camera.center_world();
  const Eigen::Vector3d to = from + Eigen::Vector3d(0.0, 0.0, -10.0);
  FreeSegments rays = {{from, to, 0.5f, 0}, {from, to, 0.0f, 0}, {from, to, 1.0f, 99}, {from, from, 1.0f, 0}};
  FreeSegments out;
  AppendCameraRaySubrays(rays, scene.views, 3, 2.0, &out);
  ASSERT_EQ(out.size(), 9u);
  const double footprint = 10.0 / std::max(camera.focal_x(), camera.focal_y());
  double max_spread = 0.0;
  for (const FreeSegment& s : out) {
    EXPECT_EQ(s.from, from);
    EXPECT_FLOAT_EQ(s.weight, 1.0f);
    EXPECT_EQ(s.view, 0);
    EXPECT_NEAR((s.to - to).dot(Eigen::Vector3d::UnitZ()), 0.0, 1e-12);  // across the ray, not along it
    max_spread = std::max(max_spread, (s.to - to).cwiseAbs().maxCoeff());
  }
  EXPECT_GT(max_spread, 0.2 * footprint);
  EXPECT_LT(max_spread, 0.5 * footprint);
}

TEST(CarveCameraRays, NoEvidenceSelectedIsAnError) {
  const testing::TempDir dir;
  Scene scene = SphereScene(1.05);
  const RayTracer tracer(scene.proxy);
  ProxyCarveStageOptions options;
  options.enabled = true;
  options.sun_rays = false;
  options.camera_rays = false;
  const std::vector<ViewMaps> maps(scene.views.size());
  const std::vector<Image> v(scene.views.size());
  EXPECT_THROW(CarveSceneProxy(&scene, tracer, maps, v, options, "f", dir.path().string()), Error);
  options.camera_rays = true;
  options.camera_subpixel = 0;
  EXPECT_THROW(CarveSceneProxy(&scene, tracer, maps, v, options, "f", dir.path().string()), Error);
}

}  // namespace
}  // namespace sunshift
