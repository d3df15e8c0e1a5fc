// Replays the fuzz seed corpus and the past crash inputs (tests/fuzz/) through the same code the
// fuzz targets run (inputs.h), in the ordinary and the ASan builds: every input must load or end in
// sunshift::Error, and every crash input gives the outcome tests/fuzz/regressions/expect.json records.
#include "inputs.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>

#include "core/error.h"
#include "testing/temp_dir.h"

namespace sunshift::fuzz {
namespace {

namespace fs = std::filesystem;
const fs::path kFuzzData = fs::path(SUNSHIFT_TEST_DATA) / ".." / "fuzz";

std::string ReadBytes(const fs::path& path) {
  std::ifstream file(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(file), std::istreambuf_iterator<char>());
}

// Runs one input through a target; "" when it loads, else the Error's message. Any other
// exception propagates and fails the test.
std::string Outcome(const std::string& target, const std::string& bytes) {
  const auto* data = reinterpret_cast<const uint8_t*>(bytes.data());
  try {
    if (target == "mesh") {
      testing::TempDir scratch;
      LoadMeshInput(data, bytes.size(), scratch.path().string());
    } else if (target == "colmap") {
      LoadColmapInput(data, bytes.size());
    } else if (target == "scene_json") {
      LoadSceneJsonInput(data, bytes.size());
    } else if (target == "image") {
      testing::TempDir scratch;
      LoadImageInput(data, bytes.size(), scratch.path().string());
    } else {
      ADD_FAILURE() << "unknown fuzz target " << target;
    }
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

std::vector<fs::path> Inputs(const fs::path& folder) {
  std::vector<fs::path> files;
  std::error_code ec;
  if (fs::is_directory(folder, ec))
    for (const auto& entry : fs::directory_iterator(folder))
      if (entry.is_regular_file()) files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  return files;
}

const char* const kTargets[] = {"mesh", "colmap", "scene_json", "image"};

TEST(FuzzCorpus, FixtureSeedsLoadWithTheirContent) {
  testing::TempDir scratch;
  const std::string ply = ReadBytes(kFuzzData / "corpus" / "mesh" / "fixture.ply");
  const Mesh mesh = LoadMeshInput(reinterpret_cast<const uint8_t*>(ply.data()), ply.size(),
                                  scratch.path().string());
  EXPECT_EQ(mesh.vertex_count(), 12u);
  EXPECT_EQ(mesh.triangle_count(), 14u);
  EXPECT_TRUE(Inputs(scratch.path()).empty()) << "the mesh target leaves its file behind";

  const std::string colmap = ReadBytes(kFuzzData / "corpus" / "colmap" / "fixture");
  const auto images = LoadColmapInput(reinterpret_cast<const uint8_t*>(colmap.data()), colmap.size());
  ASSERT_EQ(images.size(), 3u);
  EXPECT_EQ(images[0].name, "front.exr");
  EXPECT_EQ(images[2].name, "back.png");
  EXPECT_EQ(images[2].camera.model(), CameraModel::kOpenCV);

  const std::string json = ReadBytes(kFuzzData / "corpus" / "scene_json" / "fixture.json");
  const SceneFile file = LoadSceneJsonInput(reinterpret_cast<const uint8_t*>(json.data()), json.size());
  EXPECT_NEAR(file.sun_direction.x(), 0.4, 1e-4);
  EXPECT_NEAR(file.sun_direction.z(), 0.866, 1e-3);
  EXPECT_NEAR(file.sun_direction.norm(), 1.0, 1e-12);
  EXPECT_EQ(fs::path(file.proxy_path).filename(), "proxy.ply");
}

TEST(FuzzCorpus, BadSeedsEndInAnErrorNamingTheProblem) {
  // A few seeds from tests/data/bad, each with the reason the loader must give.
  const std::map<std::pair<std::string, std::string>, std::string> expected = {
      {{"mesh", "ply_index_out_of_range.ply"}, "out of range"},
      {{"mesh", "ply_huge_vertex_count.ply"}, "more than the"},
      {{"colmap", "camera_zero_focal"}, "cameras.txt:"},
      {{"colmap", "image_duplicate_name"}, "duplicate image name"},
      {{"scene_json", "sun_below_horizon.json"}, "below the horizon"},
      {{"scene_json", "json_invalid.json"}, "invalid JSON"},
      {{"image", "exr_truncated_1.exr"}, "cannot decode image"},
      {{"image", "png_header_100000x100000_0.png"}, "image header claims 100000x100000"},
  };
  for (const auto& [key, text] : expected) {
    const std::string message = Outcome(key.first, ReadBytes(kFuzzData / "corpus" / key.first / key.second));
    EXPECT_NE(message.find(text), std::string::npos) << key.first << "/" << key.second << ": " << message;
  }
}

TEST(FuzzCorpus, EverySeedLoadsOrEndsInAnError) {
  for (const char* target : kTargets) {
    const std::vector<fs::path> seeds = Inputs(kFuzzData / "corpus" / target);
    EXPECT_GE(seeds.size(), 10u) << target;
    for (const fs::path& seed : seeds) {
      SCOPED_TRACE(seed.string());
      Outcome(target, ReadBytes(seed));  // throws anything but Error: a failure
    }
  }
}

TEST(FuzzCorpus, CrashInputsGiveTheirRecordedOutcome) {
  std::ifstream expect_file(kFuzzData / "regressions" / "expect.json");
  ASSERT_TRUE(expect_file) << "tests/fuzz/regressions/expect.json is missing";
  const nlohmann::json expect = nlohmann::json::parse(expect_file);
  size_t replayed = 0;
  for (const char* target : kTargets) {
    for (const fs::path& input : Inputs(kFuzzData / "regressions" / target)) {
      const std::string key = std::string(target) + "/" + input.filename().string();
      SCOPED_TRACE(key);
      ASSERT_TRUE(expect.contains(key)) << "no recorded outcome in expect.json";
      const std::string message = Outcome(target, ReadBytes(input));
      const nlohmann::json& want = expect[key];
      if (want.is_null())
        EXPECT_EQ(message, "") << "expected to load";
      else
        EXPECT_NE(message.find(want.get<std::string>()), std::string::npos) << message;
      ++replayed;
    }
  }
  EXPECT_EQ(replayed, expect.size()) << "expect.json names inputs that are not there";
}

}  // namespace
}  // namespace sunshift::fuzz
