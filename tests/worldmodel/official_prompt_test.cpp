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

#include <filesystem>

#include "tests/test_util.h"
#include "tests/worldmodel/hf_tokenizers.h"
#include "worldmodel/anole_layout.h"

namespace uniwm::worldmodel {
namespace {

// The action prompt's ids on an Anole-layout folder with the 1554 bins added as the official
// train.py adds them, against Hugging Face tokenizers on the string HF's ChameleonProcessor
// builds (each <image> expanded, the separator appended).
TEST(OfficialPrompt, PromptIdsAreWhatHuggingFaceTokenizersGive) {
  test::TempDir dir;
  const nlohmann::json config = {{"vocab_size", 1200}, {"hidden_size", 32}, {"intermediate_size", 48}, {"num_hidden_layers", 1},
                                 {"num_attention_heads", 4}, {"max_position_embeddings", 64},
                                 {"vq_config", {{"embed_dim", 8}, {"num_embeddings", 96}, {"latent_channels", 32}, {"base_channels", 32},
                                                {"channel_multiplier", {1, 2}}, {"num_res_blocks", 1}, {"resolution", 32}}}};
  write_anole_folder(dir / "m", config, {});
  auto tok = BpeTokenizer::load(dir / "m" / "tokenizer.json");
  const auto map = ChameleonVocabularyMap::load(dir / "m", 96);
  const auto bins = official::bin_tokens();
  tok.add_special_tokens(bins);
  EXPECT_EQ(tok.encode("<dx_pos_bin_00>"), std::vector<int>{1200});
  EXPECT_EQ(tok.encode("<dyaw_neg_bin_282>"), std::vector<int>{1200 + 1553});
  tok.add_special_tokens({"<dx_pos_bin_00>"});  // known: no new id, as HF skips it
  EXPECT_EQ(tok.vocab_size(), 1200 + 1554);
  tok.save(dir / "tokenizer_with_bins.json");

  const std::string prompt = official::action_prompt(official::start_pose_text(1.5, -2.25, 0.3), official::ranges_for("recon"));
  std::vector<std::vector<int>> images(3);
  for (int i = 0; i < 3; ++i)
    for (int c = 0; c < 16; ++c) images[i].push_back((c * 7 + i * 13) % 96);
  const auto ours = official::prompt_ids(tok, map, prompt, {images[0], images[1], images[2]});
  ASSERT_EQ(ours.image_spans.size(), 3u);
  EXPECT_EQ(ours.image_spans[2].second - ours.image_spans[2].first, 18);  // markers + 16 codes
  EXPECT_EQ(ours.ids.front(), 0);
  EXPECT_EQ(ours.ids.back(), map.id_of("<reserved08706>"));

  if (!test::have_hf_tokenizers()) GTEST_SKIP() << "npm package 'tokenizers' not installed";
  // ChameleonProcessor: each "<image>" becomes <racm3:break>, N x "<image>", <eoss>.
  std::string one_image = "<racm3:break>", expanded;
  for (int c = 0; c < 16; ++c) one_image += "<image>";
  one_image += "<eoss>";
  for (std::size_t at = 0;;) {
    const std::size_t p = prompt.find("<image>", at);
    expanded += prompt.substr(at, p == std::string::npos ? std::string::npos : p - at);
    if (p == std::string::npos) break;
    expanded += one_image;
    at = p + 7;
  }
  std::string error;
  const auto theirs = test::hf_encode(dir / "tokenizer_with_bins.json", {expanded + "<reserved08706>"}, dir, error);
  ASSERT_TRUE(theirs) << error;
  std::vector<int> expected{0};
  std::size_t image = 0, code = 0;
  for (int id : (*theirs)[0]) {
    if (id == map.id_of("<image>")) {
      expected.push_back(map.image_id(images[image][code]));
      if (++code == 16) code = 0, ++image;
    } else {
      expected.push_back(id);
    }
  }
  EXPECT_EQ(image, 3u);
  EXPECT_EQ(ours.ids, expected);
}

}  // namespace
}  // namespace uniwm::worldmodel
