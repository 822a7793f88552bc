#include "planner/rollout.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>

#include "../test_util.h"
#include "rollout_fixture.h"
#include "planner/action_prompt.h"
#include "planner/evaluation.h"
#include "planner/local_components.h"
#include "planner/trainer.h"
#include "sim/generator.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"

namespace uniwm::planner {
namespace {

TEST_F(RolloutTest, FollowsAlgorithmOneStepForStep) {
  LocalBackbone local(*bundle_->model, bundle_->vocab, bundle_->images->tokens_per_image());
  LocalMemoryStore local_store(bundle_->memory);
  Recorder rec;
  RecordingBackbone backbone(local, rec);
  RecordingStore store(local_store, rec);
  CodeCache codes(*bundle_->images);
  const RolloutConfig rc = sampled_rollout(3);
  const RolloutContext ctx{bundle_->vocab, bundle_->text, bundle_->prompt_template};
  const auto r = rollout(ctx, backbone, store, inputs(codes), rc);
  ASSERT_FALSE(r.steps.empty());
  std::vector<std::string> expected{"reset"};
  for (std::size_t t = 0; t < r.steps.size(); ++t) {
    for (const char* c : {"extract", "fuse", "action+memory"}) expected.push_back(c);
    if (!r.steps[t].stop) {
      expected.push_back("image+memory");
      expected.push_back("append");
    }
  }
  EXPECT_EQ(rec.calls, expected);
  // Poses integrate the decoded actions from the start pose in the robot frame.
  ASSERT_EQ(r.poses.size(), 1 + std::count_if(r.steps.begin(), r.steps.end(), [](const RolloutStep& s) { return !s.stop; }));
  for (std::size_t t = 0; t + 1 < r.poses.size(); ++t) {
    const auto p = dataset::apply_action(r.poses[t], r.steps[t].action);
    EXPECT_NEAR(p.x, r.poses[t + 1].x, 1e-12);
    EXPECT_NEAR(p.yaw, r.poses[t + 1].yaw, 1e-12);
    EXPECT_EQ(r.steps[t].imagined.size(), 64u);
  }
}

// compact_pose: each step's action prompt shows the pose dead-reckoned from the actions taken so
// far, in the start's frame (zero at the first step).
TEST_F(RolloutTest, CompactPosePromptsCarryThePoseDeadReckonedFromTheActionsTaken) {
  using worldmodel::PromptTemplate;
  LocalBackbone local(*bundle_->model, bundle_->vocab, bundle_->images->tokens_per_image());
  LocalMemoryStore local_store(bundle_->memory);
  Recorder rec;
  RecordingBackbone backbone(local, rec);
  CodeCache codes(*bundle_->images);
  const RolloutConfig rc = sampled_rollout(4);
  const RolloutContext ctx{bundle_->vocab, bundle_->text, PromptTemplate::CompactPose};
  const RolloutInputs in = inputs(codes);
  const auto r = rollout(ctx, backbone, local_store, in, rc);
  worldmodel::PromptInputs layout;
  layout.start = layout.goal = layout.current = in.start;
  layout.current_pose = worldmodel::PosePrompt{};
  const auto span = planner::action_prompt(bundle_->vocab, bundle_->text, PromptTemplate::CompactPose, layout).current_span;
  const int after_view = span.offset + span.size + 1;
  std::size_t t = 0;
  int moved = 0;
  for (std::size_t i = 0; i < rec.generated.size(); ++i) {
    if (rec.generated[i].rfind("action", 0) != 0) continue;
    ASSERT_LT(t, r.poses.size());
    worldmodel::PromptInputs pose;
    pose.start_pose = {in.start_pose.x, in.start_pose.y, in.start_pose.yaw};
    pose.current_pose = worldmodel::PosePrompt{r.poses[t].x, r.poses[t].y, r.poses[t].yaw};
    const std::string want = worldmodel::format_pose(worldmodel::prompt_pose(pose, PromptTemplate::CompactPose), PromptTemplate::CompactPose);
    const auto& tokens = rec.prompts[i];
    std::vector<int> ids;
    for (std::size_t k = after_view; k + 1 < tokens.size(); ++k) ids.push_back(bundle_->vocab.text_id(tokens[k]));
    EXPECT_EQ(bundle_->text.decode(ids), want) << "step " << t;
    if (t == 0) {
      EXPECT_EQ(want, "0.00 0.00 0.00");
    }
    moved += want != "0.00 0.00 0.00";
    ++t;
  }
  EXPECT_EQ(t, r.steps.size());
  EXPECT_GT(moved, 0) << "the sampled rollout should move before its last step";
}

// world_anchor start_view: every image substep's prompt shows the start view as its current
// one, at the dead-reckoned pose, while each action prompt shows the view imagined the step before.
TEST_F(RolloutTest, AStartViewAnchoredRolloutImaginesEveryViewFromTheStartAndActsOnTheImaginedOne) {
  using worldmodel::PromptTemplate;
  LocalBackbone local(*bundle_->model, bundle_->vocab, bundle_->images->tokens_per_image());
  LocalMemoryStore local_store(bundle_->memory);
  Recorder rec;
  RecordingBackbone backbone(local, rec);
  CodeCache codes(*bundle_->images);
  const RolloutConfig rc = sampled_rollout(4);
  const RolloutContext ctx{bundle_->vocab, bundle_->text, PromptTemplate::CompactPose, nullptr, WorldAnchor::StartView};
  const RolloutInputs in = inputs(codes);
  const auto r = rollout(ctx, backbone, local_store, in, rc);
  // The current image is the last of a prompt's three.
  auto current_view = [&](const std::vector<int>& tokens) {
    const auto boi = std::find(tokens.rbegin(), tokens.rend(), bundle_->vocab.begin_image()).base();
    std::vector<int> view;
    for (auto it = boi; *it != bundle_->vocab.end_image(); ++it) view.push_back(bundle_->vocab.image_code(*it));
    return view;
  };
  std::size_t images = 0, actions = 0;
  for (std::size_t i = 0; i < rec.generated.size(); ++i) {
    const auto seen = current_view(rec.prompts[i]);
    if (rec.generated[i].rfind("image", 0) == 0) {
      EXPECT_EQ(seen, in.start) << "image substep " << images;
      ++images;
    } else {
      EXPECT_EQ(seen, actions == 0 ? in.start : r.steps[actions - 1].imagined) << "action substep " << actions;
      ++actions;
    }
  }
  EXPECT_EQ(actions, r.steps.size());
  ASSERT_GE(images, 2u) << "the sampled rollout should move at least twice";
  EXPECT_NE(r.steps[0].imagined, in.start) << "an untrained model sampled at temperature 1 imagines some other view";
  // The current-view model's second image substep imagines from the first imagined view.
  Recorder chained;
  RecordingBackbone chained_backbone(local, chained);
  const auto c = rollout(RolloutContext{bundle_->vocab, bundle_->text, PromptTemplate::CompactPose}, chained_backbone, local_store, in, rc);
  for (std::size_t i = 0, k = 0; i < chained.generated.size(); ++i)
    if (chained.generated[i].rfind("image", 0) == 0 && k++ == 1) {
      EXPECT_EQ(current_view(chained.prompts[i]), c.steps[0].imagined);
    }
}

// Every generate and extract of the local backbone, and how many prompt positions it reused.
class ReuseWatcher final : public Backbone {
 public:
  explicit ReuseWatcher(LocalBackbone& inner) : inner_(inner) {}
  std::vector<worldmodel::LayerKv> extract(std::span<const int> p, worldmodel::Segment s, std::span<const int> l, bool quirks) override {
    auto kv = inner_.extract(p, s, l, quirks);
    reused.push_back(inner_.last_reused_tokens());
    return kv;
  }
  std::vector<int> generate(std::span<const int> p, Role role, const worldmodel::DecodingSettings& d, const worldmodel::AttentionMemory* m) override {
    auto out = inner_.generate(p, role, d, m);
    reused.push_back(inner_.last_reused_tokens());
    return out;
  }
  void use_prefix_handle(std::uint64_t h) override { inner_.use_prefix_handle(h); }
  void release_prefix_handle(std::uint64_t h) override { inner_.release_prefix_handle(h); }
  std::vector<int> reused;

 private:
  LocalBackbone& inner_;
};

// Reusing the episode's prompt prefixes across steps and substeps changes no output, in every
// memory mode, and does reuse (the fixture's prompts share their instruction, start and goal).
TEST_F(RolloutTest, PrefixReuseAcrossStepsAndSubstepsChangesNothing) {
  CodeCache codes(*bundle_->images);
  const RolloutContext ctx{bundle_->vocab, bundle_->text, bundle_->prompt_template};
  for (MemoryMode mode : {MemoryMode::None, MemoryMode::Intra, MemoryMode::IntraCross}) {
    std::vector<RolloutResult> runs;
    std::vector<std::vector<int>> reused;
    for (bool reuse : {false, true}) {
      LocalBackbone local(*bundle_->model, bundle_->vocab, bundle_->images->tokens_per_image());
      ReuseWatcher backbone(local);
      LocalMemoryStore store(bundle_->memory);
      RolloutConfig rc;
      rc.max_steps = 4;
      rc.memory = mode;
      rc.memory_config = bundle_->memory;
      rc.decoding.sampling.temperature = 1.0f;  // an untrained model: sample so that it moves
      rc.decoding.sampling.seed = 11;
      rc.reuse_prefixes = reuse;
      runs.push_back(rollout(ctx, backbone, store, inputs(codes), rc));
      reused.push_back(backbone.reused);
    }
    const std::string what = "memory mode " + std::to_string(static_cast<int>(mode));
    ASSERT_EQ(runs[0].steps.size(), runs[1].steps.size()) << what;
    for (std::size_t t = 0; t < runs[0].steps.size(); ++t) {
      EXPECT_EQ(runs[0].steps[t].stop, runs[1].steps[t].stop) << what << " step " << t;
      EXPECT_EQ(runs[0].steps[t].action, runs[1].steps[t].action) << what << " step " << t;
      EXPECT_EQ(runs[0].steps[t].imagined, runs[1].steps[t].imagined) << what << " step " << t;
    }
    EXPECT_EQ(*std::max_element(reused[0].begin(), reused[0].end()), 0) << what << ": reuse off";
    EXPECT_GT(*std::max_element(reused[1].begin(), reused[1].end()), 0) << what << ": nothing was reused";
    EXPECT_EQ(reused[1].front(), 0) << what << ": the episode's first call has nothing to reuse";
  }
}

TEST_F(RolloutTest, MemoryModesAndTheDirectPolicy) {
  LocalBackbone local(*bundle_->model, bundle_->vocab, bundle_->images->tokens_per_image());
  LocalMemoryStore local_store(bundle_->memory);
  CodeCache codes(*bundle_->images);
  const RolloutContext ctx{bundle_->vocab, bundle_->text, bundle_->prompt_template};
  for (MemoryMode mode : {MemoryMode::None, MemoryMode::Intra}) {
    Recorder rec;
    RecordingBackbone backbone(local, rec);
    RecordingStore store(local_store, rec);
    RolloutConfig rc;
    rc.max_steps = 2;
    rc.memory = mode;
    rc.memory_config = bundle_->memory;
    rc.imagine = mode == MemoryMode::Intra;
    rollout(ctx, backbone, store, inputs(codes), rc);
    for (const auto& c : rec.calls) {
      EXPECT_NE(c, "fuse");
      EXPECT_NE(c, "append");
      if (mode == MemoryMode::None) {
        EXPECT_EQ(c.find("memory"), std::string::npos) << c;
        EXPECT_NE(c, "extract");
        EXPECT_NE(c, "image");  // the direct policy does not imagine
      }
    }
  }
  EXPECT_EQ(parse_memory_mode("intra+cross"), MemoryMode::IntraCross);
  EXPECT_THROW_WITH(parse_memory_mode("all"), UsageError, "unknown memory mode 'all'");
}

// The separate planner + world-model pair: each role goes to its own model, memory is refused,
// and the evaluation runs it as one more variant; a pair that does not share tokens is refused.
TEST_F(RolloutTest, SeparatePairRoutesRolesAndIsEvaluated) {
  auto pair_config = [&](const std::string& out, const std::string& roles) {
    return nlohmann::json{{"data", {(dir_->path() / "campus").string()}},
                          {"out", (dir_->path() / out).string()},
                          {"image_tokenizer", (dir_->path() / "m" / "image_tokenizer.safetensors").string()},
                          {"model", {{"hidden_size", 32}, {"intermediate_size", 48}, {"num_hidden_layers", 2}, {"num_attention_heads", 2}}},
                          {"roles", roles}, {"steps", 2}, {"batch", 2}, {"threads", 1}};
  };
  train(TrainConfig::from_json(pair_config("pair-planner", "planner"), "p"));
  train(TrainConfig::from_json(pair_config("pair-world", "world"), "w"));
  EXPECT_THROW_WITH(TrainConfig::from_json(pair_config("x", "neither"), "cfg.json"), Error, "field 'roles'");
  // Mixed precision is the config's "compute": the same seed trains other weights, and the
  // written config says what ran.
  auto mixed = pair_config("pair-planner-bf16", "planner");
  mixed["compute"] = "bf16";
  train(TrainConfig::from_json(mixed, "m"));
  EXPECT_FALSE(same_bytes_of(dir_->path() / "pair-planner" / "model.safetensors", dir_->path() / "pair-planner-bf16" / "model.safetensors"));
  EXPECT_EQ(worldmodel::read_json_file(dir_->path() / "pair-planner-bf16" / "train_config.json", "test").at("compute"), "bf16");
  mixed["compute"] = "fp8";
  EXPECT_THROW_WITH(TrainConfig::from_json(mixed, "cfg.json"), Error, "cfg.json: field 'compute': matmul precision 'fp8'");
  const ModelBundle planner = ModelBundle::load(dir_->path() / "pair-planner");
  const ModelBundle world = ModelBundle::load(dir_->path() / "pair-world");
  EXPECT_FALSE(same_bytes_of(dir_->path() / "pair-planner" / "model.safetensors", dir_->path() / "pair-world" / "model.safetensors"));
  LocalBackbone p(*planner.model, planner.vocab, planner.images->tokens_per_image());
  LocalBackbone w(*world.model, world.vocab, world.images->tokens_per_image());
  Recorder planner_calls, world_calls;
  RecordingBackbone rp(p, planner_calls), rw(w, world_calls);
  PairBackbone pair(rp, rw);
  LocalMemoryStore store(planner.memory);
  CodeCache codes(*planner.images);
  RolloutConfig rc;
  rc.max_steps = 2;
  rc.memory = MemoryMode::None;
  const RolloutResult r = rollout({planner.vocab, planner.text, planner.prompt_template}, pair, store, inputs(codes), rc);
  for (const auto& c : planner_calls.calls) EXPECT_EQ(c, "action");
  for (const auto& c : world_calls.calls) EXPECT_EQ(c, "image");
  EXPECT_EQ(planner_calls.calls.size(), r.steps.size());
  EXPECT_EQ(world_calls.calls.size(), r.steps.size() - (r.stopped ? 1 : 0));
  EXPECT_THROW_WITH(pair.extract(std::vector<int>{1, 2}, {0, 1}, std::vector<int>{0}, false), Error, "without memory");

  EvalConfig c = quick_eval("eval-pair", 1);
  c.pair_planner = (dir_->path() / "pair-planner").string();
  c.pair_world = (dir_->path() / "pair-world").string();
  const auto m = evaluate(c);
  ASSERT_TRUE(m["campus"].contains("separate-pair"));
  EXPECT_EQ(m["campus"]["separate-pair"]["episodes"], 1);
  // The fixture model has its own 16-code tokenizer; the pair's world model shares it, but a
  // model with another codebook does not.
  auto other = pair_config("other-world", "world");
  other.erase("image_tokenizer");
  other["tokenizer"] = {{"codebook_size", 8}, {"kmeans_iterations", 2}};
  train(TrainConfig::from_json(other, "o"));
  c.pair_world = (dir_->path() / "other-world").string();
  EXPECT_THROW_WITH(evaluate(c), Error, "separate pair");
  c.pair_world.clear();
  EXPECT_THROW_WITH(evaluate(c), UsageError, "both a planner and a world model");
}

// Predict both: the image substep continues the action prompt right after the predicted move,
// under the same memory, and the evaluation runs such a model as its own variant; a model
// trained interleaved is refused there.
TEST_F(RolloutTest, PredictBothContinuesTheActionPromptAndIsEvaluated) {
  nlohmann::json tc = {{"data", {(dir_->path() / "campus").string()}},
                       {"out", (dir_->path() / "both").string()},
                       {"image_tokenizer", (dir_->path() / "m" / "image_tokenizer.safetensors").string()},
                       {"model", {{"hidden_size", 32}, {"intermediate_size", 48}, {"num_hidden_layers", 3}, {"num_attention_heads", 2}}},
                       {"step_strategy", "predict_both"}, {"steps", 2}, {"batch", 2}, {"threads", 1}};
  train(TrainConfig::from_json(tc, "both"));
  const ModelBundle both = ModelBundle::load(dir_->path() / "both");
  ASSERT_EQ(both.step_strategy, StepStrategy::PredictBoth);
  LocalBackbone local(*both.model, both.vocab, both.images->tokens_per_image());
  LocalMemoryStore local_store(both.memory);
  Recorder rec;
  RecordingBackbone backbone(local, rec);
  CodeCache codes(*both.images);
  RolloutConfig rc;
  rc.max_steps = 3;
  rc.memory_config = both.memory;
  rc.step_strategy = StepStrategy::PredictBoth;
  rc.decoding.sampling.temperature = 1.0f;
  rc.decoding.sampling.seed = 5;
  const RolloutContext ctx{both.vocab, both.text, both.prompt_template};
  const RolloutResult r = rollout(ctx, backbone, local_store, inputs(codes), rc);
  int images = 0;
  for (std::size_t i = 0; i < rec.generated.size(); ++i) {
    if (rec.generated[i] != "image+memory") continue;
    ++images;
    ASSERT_GT(i, 0u);
    ASSERT_EQ(rec.generated[i - 1], "action+memory");
    std::vector<int> expected = rec.prompts[i - 1];
    expected.insert(expected.end(), rec.outputs[i - 1].begin(), rec.outputs[i - 1].end());
    EXPECT_EQ(rec.prompts[i], expected) << "the image continues the action prompt and the move";
  }
  EXPECT_EQ(images, static_cast<int>(r.steps.size()) - (r.stopped ? 1 : 0));
  ASSERT_GT(images, 0) << "the sampled rollout should move at least once";
  // Interleave: the image prompt is the visualization prompt.
  worldmodel::PromptInputs pin;
  pin.start = codes.codes(dataset::load_episodes(dir_->path() / "campus")[0].frames.front());
  pin.goal = pin.current = pin.start;
  const std::vector<worldmodel::ActionBin> bins = both.vocab.actions().encode(std::vector<double>{1.0, 0.0, 0.1});
  const auto viz = worldmodel::visualization_prompt(both.vocab, both.text, both.prompt_template, pin, bins);
  EXPECT_EQ(image_prompt(ctx, StepStrategy::Interleave, pin, bins).tokens, viz.tokens);
  EXPECT_EQ(image_prompt(ctx, StepStrategy::Interleave, pin, bins).current_span.offset, viz.current_span.offset);

  EvalConfig c = quick_eval("eval-both", 1);
  c.predict_both = (dir_->path() / "both").string();
  const auto m = evaluate(c);
  ASSERT_TRUE(m["campus"].contains("predict-both/none"));
  EXPECT_EQ(m["campus"]["predict-both/none"]["episodes"], 1);
  EXPECT_EQ(nlohmann::json::parse(test::read_bytes(dir_->path() / "eval-both" / "settings.json"))["predict_both"], c.predict_both);
  c.predict_both = (dir_->path() / "m").string();
  EXPECT_THROW_WITH(evaluate(c), UsageError, "--predict-both " + c.predict_both + " was trained with step_strategy interleave");
  c.predict_both.clear();
  c.memory_modes.clear();
  EXPECT_THROW_WITH(evaluate(c), UsageError, "--memory names no variant");
}

}  // namespace
}  // namespace uniwm::planner
