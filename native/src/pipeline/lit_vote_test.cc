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

TEST(LitVote, LightingJsonRecordsTheVoteAndAbsentMeansThreshold) {
  testing::TempDir dir;
  const LightingModel old = ReadLightingModel(dir.Write("old.json", LightingJson("")));
  EXPECT_EQ(FusionOptionsOf(old).lit_vote, LitVote::kThreshold);  // written before the record: the vote that made it
  const LightingModel no_vote = ReadLightingModel(dir.Write("nv.json", LightingJson(R"({"fused": {"triangles": 3}})")));
  EXPECT_EQ(FusionOptionsOf(no_vote).lit_vote, LitVote::kThreshold);
  const LightingModel t = ReadLightingModel(dir.Write("t.json", LightingJson(R"({"fused": {"lit_vote": "threshold"}})")));
  EXPECT_EQ(FusionOptionsOf(t).lit_vote, LitVote::kThreshold);
  const LightingModel c = ReadLightingModel(dir.Write("c.json", LightingJson(R"({"fused": {"lit_vote": "continuous"}})")));
  EXPECT_EQ(FusionOptionsOf(c).lit_vote, LitVote::kContinuous);
  const LightingModel n = ReadLightingModel(dir.Write("n.json", LightingJson(R"({"fused": {"lit_vote": "narrow"}})")));
  EXPECT_EQ(FusionOptionsOf(n).lit_vote, LitVote::kNarrow);
  EXPECT_EQ(FusionOptionsOf(n).narrow_v_ramp, FusionOptions().narrow_v_ramp);  // no parameters: the defaults
  EXPECT_EQ(FusionOptionsOf(n).narrow_max_lit, FusionOptions().narrow_max_lit);
  const LightingModel np = ReadLightingModel(dir.Write(
      "np.json",
      LightingJson(R"({"fused": {"lit_vote": "narrow", "narrow_vote": {"v_ramp": 0.1, "cluster_ramp": 0.5, "max_lit": 2.5}}})")));
  EXPECT_EQ(FusionOptionsOf(np).narrow_v_ramp, 0.1);
  EXPECT_EQ(FusionOptionsOf(np).narrow_cluster_ramp, 0.5);
  EXPECT_EQ(FusionOptionsOf(np).narrow_max_lit, 2.5);
  // The narrow parameters of a threshold vote are ignored (and do not change its options).
  const LightingModel tp = ReadLightingModel(dir.Write(
      "tp.json", LightingJson(R"({"fused": {"lit_vote": "threshold", "narrow_vote": {"v_ramp": 7}}})")));
  EXPECT_EQ(FusionOptionsOf(tp).lit_vote, LitVote::kThreshold);
  EXPECT_EQ(FusionOptionsOf(tp).narrow_v_ramp, FusionOptions().narrow_v_ramp);
  for (const char* bad : {R"({"fused": {"lit_vote": "narrow", "narrow_vote": {"v_ramp": 1.5}}})",
                          R"({"fused": {"lit_vote": "narrow", "narrow_vote": {"cluster_ramp": -0.1}}})",
                          R"({"fused": {"lit_vote": "narrow", "narrow_vote": {"max_lit": "3"}}})",
                          R"({"fused": {"lit_vote": "narrow", "narrow_vote": [0.05]}})"}) {
    const std::string path = dir.Write("badn.json", LightingJson(bad));
    try {
      ReadLightingModel(path);
      ADD_FAILURE() << "accepted " << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("casters.fused.narrow_vote"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
  }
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
