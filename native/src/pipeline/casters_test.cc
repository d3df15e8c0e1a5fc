#include "pipeline/casters.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "io/mesh_io.h"
#include "testing/temp_dir.h"

namespace sunshift {
namespace {

namespace fs = std::filesystem;

// Two views of a unit square, their "layers" files (any bytes: the fingerprint reads bytes only).
Scene TwoViewScene(const testing::TempDir& dir) {
  Scene scene;
  scene.proxy.vertices.resize(4, 3);
  scene.proxy.vertices << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0;
  scene.proxy.triangles.resize(2, 3);
  scene.proxy.triangles << 0, 1, 2, 0, 2, 3;
  for (const char* name : {"a", "b"}) {
    scene.views.push_back(View{name, "", Camera(CameraModel::kPinhole, 8, 6, {10, 10, 4, 3},
                                                Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 5)), {}});
    dir.Write(std::string("layers/") + name + ".exr", std::string("layers of ") + name);
  }
  return scene;
}

Mesh Triangle(float z) {
  Mesh mesh;
  mesh.vertices.resize(3, 3);
  mesh.vertices << 0, 0, z, 1, 0, z, 0, 1, z;
  mesh.triangles.resize(1, 3);
  mesh.triangles << 0, 1, 2;
  return mesh;
}

const Eigen::Vector3d kSun = Eigen::Vector3d(1, 0, 1).normalized(), kUp = Eigen::Vector3d::UnitZ();

TEST(FusedCaster, RoundTripGivesTheWrittenMeshAndCounts) {
  testing::TempDir dir;
  const Scene scene = TwoViewScene(dir);
  const std::string layers = dir.File("layers");
  const std::string fingerprint = FusedCasterFingerprint(scene, kSun, kUp, layers);
  EXPECT_EQ(fingerprint.size(), 16u);
  EXPECT_EQ(fingerprint, FusedCasterFingerprint(scene, kSun, kUp, layers));  // deterministic
  const Mesh fused = Triangle(2.0f);
  FusionCounts counts;
  counts.triangles_in = 7;
  counts.triangles_removed = 6;
  counts.lit_rays = 42;
  WriteFusedCaster(dir.path().string(), fused, counts, fingerprint);
  FusionCounts read_counts;
  std::string why;
  const std::shared_ptr<const Mesh> loaded = ReadFusedCaster(dir.path().string(), fingerprint, &read_counts, &why);
  ASSERT_TRUE(loaded) << why;
  EXPECT_EQ(loaded->vertices, fused.vertices);
  EXPECT_EQ(loaded->triangles, fused.triangles);
  EXPECT_EQ(read_counts.triangles_in, 7u);
  EXPECT_EQ(read_counts.triangles_removed, 6u);
  EXPECT_EQ(read_counts.lit_rays, 42u);
}

TEST(FusedCaster, EveryInputChangesTheFingerprint) {
  testing::TempDir dir;
  Scene scene = TwoViewScene(dir);
  const std::string layers = dir.File("layers");
  const std::string base = FusedCasterFingerprint(scene, kSun, kUp, layers);
  EXPECT_NE(FusedCasterFingerprint(scene, Eigen::Vector3d(1, 0.001, 1).normalized(), kUp, layers), base);
  EXPECT_NE(FusedCasterFingerprint(scene, kSun, Eigen::Vector3d(0, 0.001, 1).normalized(), layers), base);
  Scene moved_proxy = scene;
  moved_proxy.proxy.vertices(2, 2) = 1e-3f;
  EXPECT_NE(FusedCasterFingerprint(moved_proxy, kSun, kUp, layers), base);
  Scene moved_camera = scene;
  moved_camera.views[1].camera = Camera(CameraModel::kPinhole, 8, 6, {10, 10, 4, 3}, Eigen::Quaterniond::Identity(),
                                        Eigen::Vector3d(0, 0, 5.001));
  EXPECT_NE(FusedCasterFingerprint(moved_camera, kSun, kUp, layers), base);
  dir.Write("layers/b.exr", "layers of B");  // one byte of one view's layers
  EXPECT_NE(FusedCasterFingerprint(scene, kSun, kUp, layers), base);
  dir.Write("layers/b.exr", "layers of b");
  EXPECT_EQ(FusedCasterFingerprint(scene, kSun, kUp, layers), base);
}

TEST(FusedCaster, MissingStaleOrForeignFilesAreNotLoaded) {
  testing::TempDir dir;
  const Scene scene = TwoViewScene(dir);
  const std::string out = dir.path().string();
  const std::string fingerprint = FusedCasterFingerprint(scene, kSun, kUp, dir.File("layers"));
  std::string why;
  EXPECT_FALSE(ReadFusedCaster(out, fingerprint, nullptr, &why));
  EXPECT_NE(why.find("fused.json not found"), std::string::npos) << why;

  WriteFusedCaster(out, Triangle(2.0f), {}, fingerprint);
  EXPECT_FALSE(ReadFusedCaster(out, "0123456789abcdef", nullptr, &why));
  EXPECT_NE(why.find("stale"), std::string::npos) << why;

  // A PLY that is not the one the stamp describes (another run's, edited by hand).
  WritePly(dir.File("casters/fused.ply"), Triangle(3.0f));
  EXPECT_FALSE(ReadFusedCaster(out, fingerprint, nullptr, &why));
  EXPECT_NE(why.find("does not match its stamp"), std::string::npos) << why;

  // Unreadable PLY and stamp: refused with the reason, never thrown.
  dir.Write("casters/fused.ply", "ply\nformat ascii 1.0\nelement vertex 3\n");
  EXPECT_FALSE(ReadFusedCaster(out, fingerprint, nullptr, &why));
  EXPECT_NE(why.find("fused.ply"), std::string::npos) << why;
  dir.Write("casters/fused.json", "{ not json");
  EXPECT_FALSE(ReadFusedCaster(out, fingerprint, nullptr, &why));
  EXPECT_NE(why.find("not valid JSON"), std::string::npos) << why;
  for (const char* stamp : {"[1, 2]", R"({"format": 5})", R"({"format": "sunshift-fused-caster/1", "inputs": 7})"}) {
    dir.Write("casters/fused.json", stamp);
    EXPECT_FALSE(ReadFusedCaster(out, fingerprint, nullptr, &why)) << stamp;
  }
  dir.Write("casters/fused.json", R"({"format": "sunshift-fused-caster/1", "inputs": ")" + fingerprint +
                                      R"(", "fusion": {"triangles_in": "x"}})");
  EXPECT_FALSE(ReadFusedCaster(out, fingerprint, nullptr, &why));
  EXPECT_NE(why.find("lacks the fusion counts"), std::string::npos) << why;
}

TEST(FusedCaster, EmptyFusedCasterHasNoPlyAndLoadsEmpty) {
  testing::TempDir dir;
  const Scene scene = TwoViewScene(dir);
  const std::string out = dir.path().string();
  const std::string fingerprint = FusedCasterFingerprint(scene, kSun, kUp, dir.File("layers"));
  WritePly(dir.File("casters/fused.ply"), Triangle(1.0f));  // an earlier run's
  WriteFusedCaster(out, Mesh(), {}, fingerprint);
  EXPECT_FALSE(fs::exists(dir.File("casters/fused.ply")));
  std::string why;
  const std::shared_ptr<const Mesh> loaded = ReadFusedCaster(out, fingerprint, nullptr, &why);
  ASSERT_TRUE(loaded) << why;
  EXPECT_EQ(loaded->triangle_count(), 0u);
}

}  // namespace
}  // namespace sunshift
