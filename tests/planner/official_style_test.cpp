// The official UniWM conventions on an Anole-layout folder: the vocabulary (image ids from
// vocabulary_map in any order, the bins where the tokenizer put them, no <stop>), the official
// prompt template as the rollout builds it, and the action text read as navigation.py reads it.
#include <gtest/gtest.h>

#include <algorithm>
#include <nlohmann/json.hpp>
#include <random>

#include "../test_util.h"
#include "planner/action_prompt.h"
#include "planner/local_components.h"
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

// Test doubles for the rollout's parts: a tokenizer whose re-read view is each code plus one
// (so the number of re-reads shows in the prompt), and a backbone that answers a fixed move and
// a fixed view (or no view) and keeps the action prompts it was sent.
class ShiftingTokenizer final : public ImageTokenizer {
 public:
  std::string kind() const override { return "shifting"; }
  int image_size() const override { return 32; }
  int tokens_per_image() const override { return 16; }
  int codebook_size() const override { return 96; }
  const Codebook& codebook() const override { throw Error("unused"); }
  std::vector<int> encode(const cv::Mat&) const override { throw Error("unused"); }
  cv::Mat decode(std::span<const int>) const override { throw Error("unused"); }
  cv::Mat preprocess(const cv::Mat&) const override { throw Error("unused"); }
  std::vector<int> reencode(std::span<const int> ids) const override {
    std::vector<int> out;
    for (int c : ids) out.push_back((c + 1) % 96);
    return out;
  }
};

class ScriptedBackbone final : public Backbone {
 public:
  ScriptedBackbone(const Vocabulary& v, const BpeTokenizer& tok, int fail_at_view) : v_(v), tok_(tok), fail_at_view_(fail_at_view) {}
  std::vector<LayerKv> extract(std::span<const int>, Segment, std::span<const int>, bool) override { return {}; }
  std::vector<int> generate(std::span<const int> prompt, Role role, const DecodingSettings&, const AttentionMemory*) override {
    if (role == Role::Action) {
      action_prompts.emplace_back(prompt.begin(), prompt.end());
      return tok_.encode("Move by dx: <dx_pos_bin_05>, dy: <dy_pos_bin_00>, dyaw: <dyaw_pos_bin_00><reserved08706>");
    }
    if (++views == fail_at_view_) return {tok_.encode("no").front(), v_.eos()};
    std::vector<int> out = {tok_.encode("a").front(), v_.begin_image()};
    for (int c = 0; c < 16; ++c) out.push_back(v_.image_token((c * 7 + views) % 96));
    out.push_back(v_.end_image());
    return out;
  }
  std::vector<std::vector<int>> action_prompts;
  int views = 0;

 private:
  const Vocabulary& v_;
  const BpeTokenizer& tok_;
  int fail_at_view_;
};

// The official loop: the start view re-read once before the first prompt, each imagined view
// twice (sanitised, then encoded again by the next prompt), no view after the last action, and a
// step that opens no image ends the trajectory (GENERATION_FAILED) before anything more runs.
TEST_F(OfficialStyle, RolloutRereadsEveryViewAndEndsWhereNoViewWasGenerated) {
  const auto tok = BpeTokenizer::load(dir_ / "m" / "tokenizer.json");
  const auto map = ChameleonVocabularyMap::load(dir_ / "m", 96);
  const Vocabulary v = Vocabulary::anole(map, tok, 2754, "m");
  const ShiftingTokenizer images;
  const RolloutContext ctx{v, tok, PromptTemplate::Official, &images};
  RolloutInputs in;
  for (int c = 0; c < 16; ++c) in.start.push_back(c), in.goal.push_back(95 - c);
  in.start_pose = {0.5, 0.25, 0.1};
  in.dataset = "recon";
  RolloutConfig config;
  config.max_steps = 3;
  config.memory = MemoryMode::None;
  LocalMemoryStore store(config.memory_config);
  auto expected_prompt = [&](const std::vector<int>& current) {
    return action_prompt(v, tok, PromptTemplate::Official, PromptInputs{in.start, in.goal, current, {0.5, 0.25, 0.1}, "recon"}).tokens;
  };
  auto shifted = [](std::vector<int> c, int by) {
    for (int& x : c) x = (x + by) % 96;
    return c;
  };

  ScriptedBackbone backbone(v, tok, 0);
  const RolloutResult r = rollout(ctx, backbone, store, in, config);
  ASSERT_EQ(r.steps.size(), 3u);
  EXPECT_FALSE(r.stopped || r.view_failed);
  EXPECT_EQ(backbone.views, 2) << "no view after the last step's action";
  EXPECT_TRUE(r.steps[2].imagined.empty());
  ASSERT_EQ(backbone.action_prompts.size(), 3u);
  EXPECT_EQ(backbone.action_prompts[0], expected_prompt(shifted(in.start, 1)));
  ASSERT_EQ(r.steps[0].imagined.size(), 16u);
  EXPECT_EQ(r.steps[0].imagined[1], 8) << "the codes after <boi>, the text before it skipped";
  EXPECT_EQ(backbone.action_prompts[1], expected_prompt(shifted(r.steps[0].imagined, 2)));
  EXPECT_EQ(backbone.action_prompts[2], expected_prompt(shifted(r.steps[1].imagined, 2)));
  EXPECT_NEAR(r.poses.back().x, 0.5 + 3 * 0.05, 1e-9);

  ScriptedBackbone failing(v, tok, 2);
  const RolloutResult f = rollout(ctx, failing, store, in, config);
  ASSERT_EQ(f.steps.size(), 2u);
  EXPECT_TRUE(f.view_failed);
  EXPECT_TRUE(f.steps[1].view_failed && f.steps[1].imagined.empty());
  EXPECT_EQ(failing.action_prompts.size(), 2u) << "nothing runs after the failed view";
  EXPECT_EQ(f.poses.size(), 3u) << "the failed step's move is kept, as the official code keeps it";

  EXPECT_THROW_WITH(rollout(RolloutContext{v, tok, PromptTemplate::Official}, backbone, store, in, config), Error, "image tokenizer");
  std::vector<int> cut = {v.begin_image(), v.image_token(3)};
  EXPECT_THROW_WITH(read_view(v, cut, 16), Error, "no image of 16 codes");
  EXPECT_FALSE(read_view(v, std::vector<int>{v.eos()}, 16));
}

}  // namespace
}  // namespace uniwm::planner
