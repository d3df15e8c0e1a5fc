// lighting.json's casters.fused.lit_vote, as relight and eval read it back (ReadLightingModel) and
// turn it into the fusion's options (FusionOptionsOf).
#include <gtest/gtest.h>

#include <string>

#include "core/error.h"
#include "pipeline/relight.h"
#include "testing/temp_dir.h"

namespace sunshift {
namespace {

// A minimal lighting.json with `casters` (a JSON value, or empty for none).
std::string LightingJson(const std::string& casters) {
  return std::string(R"j({"scene": "/nowhere", "sun": {"direction": [0, 0, 1], "color": [1, 1, 1]},)j") +
         R"j("main_plane": {"normal": [0, 0, 1]}, "sky": {"model": "constant (mean observed sky)"})j" +
         (casters.empty() ? "" : ", \"casters\": " + casters) + "}";
}

TEST(LitVote, LightingJsonRecordsTheVoteAndAbsentMeansTheDefault) {
  testing::TempDir dir;
  const LightingModel old = ReadLightingModel(dir.Write("old.json", LightingJson("")));
  EXPECT_EQ(FusionOptionsOf(old).lit_vote, FusionOptions().lit_vote);
  const LightingModel no_vote = ReadLightingModel(dir.Write("nv.json", LightingJson(R"({"fused": {"triangles": 3}})")));
  EXPECT_EQ(FusionOptionsOf(no_vote).lit_vote, FusionOptions().lit_vote);
  const LightingModel t = ReadLightingModel(dir.Write("t.json", LightingJson(R"({"fused": {"lit_vote": "threshold"}})")));
  EXPECT_EQ(FusionOptionsOf(t).lit_vote, LitVote::kThreshold);
  const LightingModel c = ReadLightingModel(dir.Write("c.json", LightingJson(R"({"fused": {"lit_vote": "continuous"}})")));
  EXPECT_EQ(FusionOptionsOf(c).lit_vote, LitVote::kContinuous);
  for (const char* bad : {R"({"fused": {"lit_vote": "soft"}})", R"({"fused": {"lit_vote": 1}})"}) {
    const std::string path = dir.Write("bad.json", LightingJson(bad));
    try {
      ReadLightingModel(path);
      ADD_FAILURE() << "accepted " << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("casters.fused.lit_vote"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace sunshift
