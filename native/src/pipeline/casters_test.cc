#include "pipeline/casters.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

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

// The stamp's fingerprint with the layers files read.
std::string Fingerprint(const Scene& scene, const Eigen::Vector3d& sun, const Eigen::Vector3d& up,
                        const std::string& layers_dir) {
  return FusedCasterFingerprint(scene, sun, up, FingerprintLayersFiles(scene, layers_dir));
}

TEST(FusedCaster, RoundTripGivesTheWrittenMeshAndCounts) {
  testing::TempDir dir;
  const Scene scene = TwoViewScene(dir);
  const std::string layers = dir.File("layers");
  const std::string fingerprint = Fingerprint(scene, kSun, kUp, layers);
  EXPECT_EQ(fingerprint.size(), 16u);
  EXPECT_EQ(fingerprint, Fingerprint(scene, kSun, kUp, layers));  // deterministic
  const Mesh fused = Triangle(2.0f);
  FusionCounts counts;
  counts.triangles_in = 7;
  counts.triangles_removed = 6;
  counts.lit_rays = 42;
  WriteFusedCaster(dir.path().string(), fused, counts, fingerprint, FingerprintLayersFiles(scene, layers));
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
  const std::string base = Fingerprint(scene, kSun, kUp, layers);
  EXPECT_NE(Fingerprint(scene, Eigen::Vector3d(1, 0.001, 1).normalized(), kUp, layers), base);
  EXPECT_NE(Fingerprint(scene, kSun, Eigen::Vector3d(0, 0.001, 1).normalized(), layers), base);
  Scene moved_proxy = scene;
  moved_proxy.proxy.vertices(2, 2) = 1e-3f;
  EXPECT_NE(Fingerprint(moved_proxy, kSun, kUp, layers), base);
  Scene moved_camera = scene;
  moved_camera.views[1].camera = Camera(CameraModel::kPinhole, 8, 6, {10, 10, 4, 3}, Eigen::Quaterniond::Identity(),
                                        Eigen::Vector3d(0, 0, 5.001));
  EXPECT_NE(Fingerprint(moved_camera, kSun, kUp, layers), base);
  dir.Write("layers/b.exr", "layers of B");  // one byte of one view's layers
  EXPECT_NE(Fingerprint(scene, kSun, kUp, layers), base);
  dir.Write("layers/b.exr", "layers of b");
  EXPECT_EQ(Fingerprint(scene, kSun, kUp, layers), base);
}

// A session open takes the layers files' fingerprints from the stamp while none of them changed
// since it was written, and reads the files as soon as one did, even to the same size and mtime.
TEST(FusedCaster, StampedLayersFingerprintsHoldUntilALayersFileChanges) {
  testing::TempDir dir;
  const Scene scene = TwoViewScene(dir);
  const std::string out = dir.path().string(), layers = dir.File("layers");
  EXPECT_TRUE(StampedLayersFingerprints(scene, out).empty());  // no stamp
  const LayersFingerprints read = FingerprintLayersFiles(scene, layers);
  ASSERT_EQ(read.size(), 2u);
  EXPECT_NE(read.at("a"), read.at("b"));
  const std::string fingerprint = Fingerprint(scene, kSun, kUp, layers);
  auto stamp = [&](const LayersFingerprints& stamped) {
    // The kernel stamps file times from a clock that ticks every few ms: a stamp written in the
    // tick of a layers file's change would not count as later (and the files would be read).
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    WriteFusedCaster(out, Triangle(2.0f), {}, fingerprint, stamped);
  };
  auto loads = [&] {
    std::string why;
    return ReadFusedCaster(out, FusedCasterFingerprint(scene, kSun, kUp, CurrentLayersFingerprints(scene, out)),
                           nullptr, &why) != nullptr;
  };
  stamp(read);
  EXPECT_EQ(StampedLayersFingerprints(scene, out), read);
  EXPECT_EQ(CurrentLayersFingerprints(scene, out), read);
  EXPECT_TRUE(loads());
  // The stamp's fingerprints are taken as they are, the files unread: another stamp's give another.
  LayersFingerprints other = read;
  other["a"] ^= 1u;
  stamp(other);
  EXPECT_EQ(StampedLayersFingerprints(scene, out), other);
  EXPECT_FALSE(loads());
  stamp(read);
  EXPECT_TRUE(loads());

  // One byte of b, the same size, its modification time set back: its ctime is past the stamp's.
  const std::string b = dir.File("layers/b.exr");
  const fs::file_time_type mtime = fs::last_write_time(b);
  dir.Write("layers/b.exr", "layers of B");
  fs::last_write_time(b, mtime);
  EXPECT_TRUE(StampedLayersFingerprints(scene, out).empty());
  EXPECT_NE(CurrentLayersFingerprints(scene, out).at("b"), read.at("b"));
  EXPECT_FALSE(loads());
  // The old bytes back: the files are read (b changed after the stamp), and the stamp matches.
  dir.Write("layers/b.exr", "layers of b");
  EXPECT_TRUE(StampedLayersFingerprints(scene, out).empty());
  EXPECT_EQ(CurrentLayersFingerprints(scene, out), read);
  EXPECT_TRUE(loads());
  // A stamp that misses a view's fingerprint, or a missing layers file: read.
  stamp({{"b", read.at("b")}});
  EXPECT_TRUE(StampedLayersFingerprints(scene, out).empty());
  stamp(read);
  EXPECT_EQ(StampedLayersFingerprints(scene, out), read);
  fs::remove(dir.File("layers/a.exr"));
  EXPECT_TRUE(StampedLayersFingerprints(scene, out).empty());
  EXPECT_FALSE(loads());
}

TEST(FusedCaster, MissingStaleOrForeignFilesAreNotLoaded) {
  testing::TempDir dir;
  const Scene scene = TwoViewScene(dir);
  const std::string out = dir.path().string();
  const std::string fingerprint = Fingerprint(scene, kSun, kUp, dir.File("layers"));
  std::string why;
  EXPECT_FALSE(ReadFusedCaster(out, fingerprint, nullptr, &why));
  EXPECT_NE(why.find("fused.json not found"), std::string::npos) << why;

  WriteFusedCaster(out, Triangle(2.0f), {}, fingerprint, {});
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
  const std::string fingerprint = Fingerprint(scene, kSun, kUp, dir.File("layers"));
  WritePly(dir.File("casters/fused.ply"), Triangle(1.0f));  // an earlier run's
  WriteFusedCaster(out, Mesh(), {}, fingerprint, {});
  EXPECT_FALSE(fs::exists(dir.File("casters/fused.ply")));
  std::string why;
  const std::shared_ptr<const Mesh> loaded = ReadFusedCaster(out, fingerprint, nullptr, &why);
  ASSERT_TRUE(loaded) << why;
  EXPECT_EQ(loaded->triangle_count(), 0u);
}

// The lit vote enters the fingerprint (a stamp fused with the other vote is stale); the threshold
// vote adds nothing to it, so stamps written before the option existed stay valid.
TEST(FusedCaster, TheLitVoteChangesTheFingerprintOnlyWhenContinuous) {
  testing::TempDir dir;
  const Scene scene = TwoViewScene(dir);
  const LayersFingerprints layers = FingerprintLayersFiles(scene, dir.File("layers"));
  FusionOptions threshold, continuous;
  threshold.lit_vote = LitVote::kThreshold;
  continuous.lit_vote = LitVote::kContinuous;
  // The threshold vote's fingerprint is the one stamps had before the vote was an option.
  const std::string plain = FusedCasterFingerprint(scene, kSun, kUp, layers, threshold);
  EXPECT_NE(FusedCasterFingerprint(scene, kSun, kUp, layers, continuous), plain);
  // The narrow vote: its own fingerprint, and each of its parameters in it; its parameters change
  // neither the threshold's nor the continuous vote's fingerprint.
  FusionOptions narrow;
  narrow.lit_vote = LitVote::kNarrow;
  const std::string n = FusedCasterFingerprint(scene, kSun, kUp, layers, narrow);
  EXPECT_EQ(FusedCasterFingerprint(scene, kSun, kUp, layers), n);  // the default since session 9
  EXPECT_NE(n, plain);
  EXPECT_NE(n, FusedCasterFingerprint(scene, kSun, kUp, layers, continuous));
  for (double FusionOptions::*field :
       {&FusionOptions::narrow_v_ramp, &FusionOptions::narrow_cluster_ramp, &FusionOptions::narrow_max_lit}) {
    FusionOptions changed = narrow, t = threshold, c = continuous;
    changed.*field += 0.01;
    t.*field += 0.01;
    c.*field += 0.01;
    EXPECT_NE(FusedCasterFingerprint(scene, kSun, kUp, layers, changed), n);
    EXPECT_EQ(FusedCasterFingerprint(scene, kSun, kUp, layers, t), plain);
    EXPECT_EQ(FusedCasterFingerprint(scene, kSun, kUp, layers, c),
              FusedCasterFingerprint(scene, kSun, kUp, layers, continuous));
  }
}

}  // namespace
}  // namespace sunshift
