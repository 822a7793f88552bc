// The official UniWM conventions on an Anole-layout folder: the vocabulary (image ids from
// vocabulary_map in any order, the bins where the tokenizer put them, no <stop>), the official
// prompt template as the rollout builds it, and the action text read as navigation.py reads it.
#include <gtest/gtest.h>

#include <algorithm>
#include <nlohmann/json.hpp>
#include <random>

#include "../test_util.h"
#include "planner/action_prompt.h"
#include "planner/rollout.h"
#include "worldmodel/anole_layout.h"
#include "worldmodel/chameleon_vocabulary_map.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/official_prompt.h"

namespace uniwm::planner {
namespace {

namespace fs = std::filesystem;
using namespace worldmodel;
using json = nlohmann::json;

class OfficialStyle : public ::testing::Test {
 protected:
  void SetUp() override {
    const json config = {{"vocab_size", 1200}, {"hidden_size", 32}, {"intermediate_size", 48}, {"num_hidden_layers", 1},
                         {"num_attention_heads", 4}, {"max_position_embeddings", 64},
                         {"vq_config", {{"embed_dim", 8}, {"num_embeddings", 96}, {"latent_channels", 32}, {"base_channels", 32},
                                        {"channel_multiplier", {1, 2}}, {"num_res_blocks", 1}, {"resolution", 32}}}};
    AnoleLayoutOptions o;
    o.bin_tokens = true;
    write_anole_folder(dir_ / "m", config, o);
    // Shuffle the image ids among themselves: no offset can pass.
    json c = read_json_file(dir_ / "m" / "config.json", "config");
    std::vector<std::string> names;
    std::vector<int> ids;
    for (auto it = c["vocabulary_map"].begin(); it != c["vocabulary_map"].end(); ++it)
      if (it.key().rfind("IMGIMG", 0) == 0) names.push_back(it.key()), ids.push_back(it.value());
    std::shuffle(ids.begin(), ids.end(), std::mt19937(3));
    for (std::size_t i = 0; i < names.size(); ++i) c["vocabulary_map"][names[i]] = ids[i];
    write_json_file(dir_ / "m" / "config.json", c);
  }
  test::TempDir dir_;
};

TEST_F(OfficialStyle, VocabularyHasTheMapsImageIdsAndTheBinsWhereTheTokenizerPutThem) {
  const auto tok = BpeTokenizer::load(dir_ / "m" / "tokenizer.json");
  const auto map = ChameleonVocabularyMap::load(dir_ / "m", 96);
  const Vocabulary v = Vocabulary::anole(map, tok, 1200 + 1554, "m");
  for (int code = 0; code < 96; ++code) {
    EXPECT_EQ(v.image_token(code), map.image_id(code)) << code;
    EXPECT_EQ(v.image_code(map.image_id(code)), code) << code;
  }
  EXPECT_NE(v.image_token(0), v.image().offset);  // shuffled
  EXPECT_EQ(v.action().offset, 1200);
  EXPECT_EQ(v.action_token({0, false, 0}), tok.token_to_id("<dx_pos_bin_00>"));
  EXPECT_EQ(v.action_token({2, true, 282}), tok.token_to_id("<dyaw_neg_bin_282>"));
  EXPECT_FALSE(v.has_stop());
  EXPECT_EQ(v.begin_image(), map.id_of("<racm3:break>"));
  EXPECT_EQ(v.end_image(), map.id_of("<eoss>"));
  EXPECT_EQ(v.end_of_turn(), map.id_of("<reserved08706>"));
  const int word = tok.encode("Move").front();
  EXPECT_EQ(v.kind(word), TokenKind::Text);
  EXPECT_EQ(v.text_token(word), word);  // the tokenizer's ids are the model's
  // It travels as JSON (nodes exchange it) with the permutation.
  const Vocabulary back = Vocabulary::from_json(v.to_json(), "round trip");
  for (int code = 0; code < 96; ++code) EXPECT_EQ(back.image_token(code), v.image_token(code));

  // Bad input, named.
  EXPECT_THROW_WITH(Vocabulary::anole(map, tok, 1200, "m"), Error, "m: the model's vocabulary of 1200 rows has no room for the bin tokens");
  const auto plain = BpeTokenizer::from_json(read_json_file(dir_ / "m" / "tokenizer.json", "t"), "t");
  auto no_bins_json = plain.to_json();
  no_bins_json["added_tokens"] = json::array();
  for (const auto& t : read_json_file(dir_ / "m" / "tokenizer.json", "t")["added_tokens"])
    if (t["id"].get<int>() < 1200) no_bins_json["added_tokens"].push_back(t);
  EXPECT_THROW_WITH(Vocabulary::anole(map, BpeTokenizer::from_json(no_bins_json, "t"), 2754, "m"), Error,
                    "tokenizer.json lacks the official bin token <dx_pos_bin_00>");
  json bad_map = read_json_file(dir_ / "m" / "config.json", "config")["vocabulary_map"];
  for (auto it = bad_map.begin(); it != bad_map.end();) it = it.key().rfind("IMGIMG", 0) == 0 ? bad_map.erase(it) : std::next(it);
  EXPECT_THROW_WITH(Vocabulary::anole(ChameleonVocabularyMap::from_json(bad_map, "config.json", 0), tok, 2754, "m"), Error,
                    "vocabulary_map has no image tokens");
}

TEST_F(OfficialStyle, PromptsAreTheOfficialOnesAndTheCurrentSpanIsTheThirdImagesCodes) {
  const auto tok = BpeTokenizer::load(dir_ / "m" / "tokenizer.json");
  const auto map = ChameleonVocabularyMap::load(dir_ / "m", 96);
  const Vocabulary v = Vocabulary::anole(map, tok, 2754, "m");
  std::vector<int> start(16), goal(16), current(16);
  for (int c = 0; c < 16; ++c) start[c] = c, goal[c] = 95 - c, current[c] = (c * 5) % 96;
  PromptInputs in{start, goal, current, {1.5, -2.25, 0.3}, "recon"};
  const Prompt p = action_prompt(v, tok, PromptTemplate::Official, in);
  const auto want = official::prompt_ids(
      tok, map, official::action_prompt(official::start_pose_text(1.5, -2.25, 0.3), official::ranges_for("recon")), {start, goal, current});
  EXPECT_EQ(p.tokens, want.ids);
  // The memory's span: the third image with its markers, as memory_bank.py takes it.
  ASSERT_EQ(p.current_span.size, 18);
  EXPECT_EQ(p.tokens[p.current_span.offset], map.id_of("<racm3:break>"));
  for (int c = 0; c < 16; ++c) EXPECT_EQ(p.tokens[p.current_span.offset + 1 + c], map.image_id(current[c]));
  EXPECT_EQ(p.tokens[p.current_span.offset + 17], map.id_of("<eoss>"));

  const std::vector<ActionBin> move{{0, false, 5}, {1, true, 3}, {2, false, 40}};
  const Prompt viz = visualization_prompt(v, tok, PromptTemplate::Official, in, move);
  const auto want_viz = official::prompt_ids(
      tok, map,
      official::viz_prompt("Move by dx: <dx_pos_bin_05>, dy: <dy_neg_bin_03>, dyaw: <dyaw_pos_bin_40>",
                           official::start_pose_text(1.5, -2.25, 0.3)),
      {start, goal, current});
  EXPECT_EQ(viz.tokens, want_viz.ids);
  EXPECT_EQ(viz.tokens[viz.current_span.offset + 1], map.image_id(current[0]));
  EXPECT_NE(viz.current_span.offset, p.current_span.offset);  // the span moves with the text
}

TEST_F(OfficialStyle, ActionTextIsReadAsTheOfficialNavigationCodeReadsIt) {
  const auto tok = BpeTokenizer::load(dir_ / "m" / "tokenizer.json");
  const auto map = ChameleonVocabularyMap::load(dir_ / "m", 96);
  const Vocabulary v = Vocabulary::anole(map, tok, 2754, "m");
  const RolloutContext ctx{v, tok, PromptTemplate::Official};
  auto read = [&](const std::string& text) {
    std::vector<int> ids = tok.encode(text);
    return read_action(ctx, ids);
  };
  const auto move = read("Move by dx: <dx_pos_bin_05>, dy: <dy_neg_bin_03>, dyaw: <dyaw_pos_bin_40><reserved08706>");
  ASSERT_TRUE(move);
  EXPECT_EQ(*move, (std::vector<ActionBin>{{0, false, 5}, {1, true, 3}, {2, false, 40}}));
  EXPECT_FALSE(read("Stop<reserved08706>"));
  EXPECT_FALSE(read(" stop "));
  EXPECT_FALSE(read("Move by dx: <dx_pos_bin_00>, dy: <dy_pos_bin_00>, dyaw: <dyaw_neg_bin_00></s>"));  // a zero move stops
  EXPECT_FALSE(read("nothing a bin could be read from"));
  const auto partial = read("dyaw: <dyaw_neg_bin_12>");  // missing dimensions are 0, as extract_bin_values
  ASSERT_TRUE(partial);
  EXPECT_EQ(*partial, (std::vector<ActionBin>{{0, false, 0}, {1, false, 0}, {2, true, 12}}));
  EXPECT_THROW_WITH(read_action(ctx, std::vector<int>{}), Error, "no action tokens");
}

}  // namespace
}  // namespace uniwm::planner
