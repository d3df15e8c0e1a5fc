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

}  // namespace
}  // namespace sunshift
