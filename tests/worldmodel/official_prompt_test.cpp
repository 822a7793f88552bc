// The official UniWM texts byte for byte: tests/worldmodel/data/official_uniwm_prompts.json
// was produced once by the authors' own prompt_builder.py and action_utils.py (its "source"
// field says which commit), so these checks compare with the official code, not with a copy.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "worldmodel/json_file.h"
#include "worldmodel/official_prompt.h"

namespace uniwm::worldmodel {
namespace {

nlohmann::json golden() {
  return read_json_file(std::string(UNIWM_SOURCE_DIR) + "/tests/worldmodel/data/official_uniwm_prompts.json", "official prompts");
}

TEST(OfficialPrompt, TextsAreTheOfficialCodesByteForByte) {
  const auto g = golden();
  ASSERT_GE(g["cases"].size(), 6u);
  for (const auto& c : g["cases"]) {
    SCOPED_TRACE(c.dump().substr(0, 120));
    const auto pose = c["pose"].get<std::vector<double>>();
    const std::string start = official::start_pose_text(pose[0], pose[1], pose[2]);
    EXPECT_EQ(official::action_prompt(start, official::ranges_for(c["dataset"])), c["action_prompt"].get<std::string>());
    std::string action = official::kStopText;
    if (c["action"].is_array()) {
      const auto a = c["action"].get<std::vector<double>>();
      action = official::action_text(a[0], a[1], a[2]);
    }
    EXPECT_EQ(action, c["action_text"].get<std::string>());
    EXPECT_EQ(official::viz_prompt(action, start), c["viz_prompt"].get<std::string>());
    const auto parsed = official::parse_action_text(action);
    if (c["parsed"].is_null()) {
      EXPECT_FALSE(parsed);
    } else {
      ASSERT_TRUE(parsed);
      const auto expected = c["parsed"].get<std::vector<double>>();
      for (int d = 0; d < 3; ++d) EXPECT_EQ((*parsed)[d], expected[d]) << "dimension " << d;
    }
  }
}

TEST(OfficialPrompt, BinTokensAreTheOfficial1554InOrder) {
  const auto expected = golden()["bin_tokens"].get<std::vector<std::string>>();
  const auto ours = official::bin_tokens();
  ASSERT_EQ(ours.size(), 1554u);
  EXPECT_EQ(ours, expected);
  EXPECT_EQ(ours[246], "<dx_pos_bin_246>");
  EXPECT_EQ(ours[247], "<dx_neg_bin_00>");
  EXPECT_EQ(ours.back(), "<dyaw_neg_bin_282>");
}

}  // namespace
}  // namespace uniwm::worldmodel
