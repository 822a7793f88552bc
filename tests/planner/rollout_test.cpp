#include "planner/rollout.h"

#include <gtest/gtest.h>

#include <fstream>

#include "../test_util.h"
#include "planner/evaluation.h"
#include "planner/local_components.h"
#include "planner/trainer.h"
#include "sim/generator.h"
#include "worldmodel/error.h"

namespace uniwm::planner {
namespace {

// Records the calls the rollout makes, forwarding to the real in-process components.
struct Recorder {
  std::vector<std::string> calls;
  std::vector<std::string> generated;               // the calls of generate alone, as in calls
  std::vector<std::vector<int>> prompts, outputs;  // ... and their prompts and outputs
};

class RecordingBackbone final : public Backbone {
 public:
  RecordingBackbone(Backbone& inner, Recorder& r) : inner_(inner), r_(r) {}
  std::vector<worldmodel::LayerKv> extract(std::span<const int> p, worldmodel::Segment s, std::span<const int> l) override {
    r_.calls.push_back("extract");
    return inner_.extract(p, s, l);
  }
  std::vector<int> generate(std::span<const int> p, Role role, const worldmodel::DecodingSettings& sp,
                            const worldmodel::AttentionMemory* m) override {
    r_.calls.push_back(std::string(role == Role::Action ? "action" : "image") + (m ? "+memory" : ""));
    r_.generated.push_back(r_.calls.back());
    r_.prompts.emplace_back(p.begin(), p.end());
    r_.outputs.push_back(inner_.generate(p, role, sp, m));
    return r_.outputs.back();
  }

 private:
  Backbone& inner_;
  Recorder& r_;
};

class RecordingStore final : public MemoryStore {
 public:
  RecordingStore(MemoryStore& inner, Recorder& r) : inner_(inner), r_(r) {}
  void reset(std::uint64_t e) override {
    r_.calls.push_back("reset");
    inner_.reset(e);
  }
  worldmodel::AttentionMemory fuse(std::uint64_t e, const memory::IntraStepMemory& m) override {
    r_.calls.push_back("fuse");
    return inner_.fuse(e, m);
  }
  void append(std::uint64_t e, const memory::IntraStepMemory& m) override {
    r_.calls.push_back("append");
    inner_.append(e, m);
  }

 private:
  MemoryStore& inner_;
  Recorder& r_;
};

class RolloutTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    sim::GenerateConfig g;
    g.style = sim::Style::Campus;
    g.trajectories = 4;
    g.seed = 2;
    sim::generate_dataset(g, dir_->path() / "campus");
    const nlohmann::json c = {{"data", {(dir_->path() / "campus").string()}}, {"out", (dir_->path() / "m").string()},
                              {"tokenizer", {{"codebook_size", 16}, {"kmeans_iterations", 2}}},
                              {"model", {{"hidden_size", 32}, {"intermediate_size", 48}, {"num_hidden_layers", 3}, {"num_attention_heads", 2}}},
                              {"steps", 1}, {"batch", 2}, {"threads", 1}};
    train(TrainConfig::from_json(c, "test"));
    bundle_ = new ModelBundle(ModelBundle::load(dir_->path() / "m"));
  }
  static void TearDownTestSuite() {
    delete bundle_;
    delete dir_;
  }
  static RolloutInputs inputs(CodeCache& codes) {
    const auto eps = dataset::load_episodes(dir_->path() / "campus");
    RolloutInputs in;
    in.start = codes.codes(eps[0].frames.front());
    in.goal = codes.codes(eps[0].frames.back());
    in.start_pose = eps[0].poses.front();
    return in;
  }
  // A small evaluation of the fixture model on campus (every trajectory a test one): memory
  // none, open loop only, no imagination metrics.
  static EvalConfig quick_eval(const std::string& out, int episodes) {
    EvalConfig c;
    c.model = (dir_->path() / "m").string();
    c.data = {(dir_->path() / "campus").string()};
    c.out = (dir_->path() / out).string();
    c.memory_modes = {"none"};
    c.max_steps = 2;
    c.max_episodes = episodes;
    c.image_episodes = 0;
    c.closed_loop = false;
    c.test_fraction = 1.0;
    c.threads = 1;
    return c;
  }
  static test::TempDir* dir_;
  static ModelBundle* bundle_;
};
test::TempDir* RolloutTest::dir_ = nullptr;

bool same_bytes_of(const std::filesystem::path& a, const std::filesystem::path& b) { return test::read_bytes(a) == test::read_bytes(b); }
ModelBundle* RolloutTest::bundle_ = nullptr;

TEST_F(RolloutTest, FollowsAlgorithmOneStepForStep) {
  LocalBackbone local(*bundle_->model, bundle_->vocab, bundle_->images->tokens_per_image());
  LocalMemoryStore local_store(bundle_->memory);
  Recorder rec;
  RecordingBackbone backbone(local, rec);
  RecordingStore store(local_store, rec);
  CodeCache codes(*bundle_->images);
  RolloutConfig rc;
  rc.max_steps = 3;
  rc.memory_config = bundle_->memory;
  rc.decoding.sampling.temperature = 1.0f;  // an untrained model: sample so that it moves
  rc.decoding.sampling.seed = 5;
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

TEST_F(RolloutTest, EvaluationWritesEveryReport) {
  EvalConfig c;
  c.model = (dir_->path() / "m").string();
  c.data = {(dir_->path() / "campus").string()};
  c.out = (dir_->path() / "eval").string();
  c.max_steps = 2;
  c.max_episodes = 1;
  c.image_episodes = 1;
  c.test_fraction = 1.0;  // every trajectory is in the test split
  c.threads = 1;
  const auto m = evaluate(c);
  for (const char* v : {"uniwm/none", "uniwm/intra", "uniwm/intra+cross", "uniwm/intra+cross/closed-loop"}) {
    ASSERT_TRUE(m["campus"].contains(v)) << v;
    const auto& r = m["campus"][v];
    EXPECT_EQ(r["episodes"], 1);
    EXPECT_GE(r["sr"].get<double>(), 0.0);
    EXPECT_GE(r["ate"].get<double>(), 0.0);
    EXPECT_GT(r["seconds_per_trajectory"].get<double>(), 0.0);
  }
  EXPECT_TRUE(m["campus"]["uniwm/intra+cross/closed-loop"].contains("collisions_per_episode"));
  EXPECT_GT(m["campus"]["imagination"]["tokenizer_psnr"].get<double>(), m["campus"]["imagination"]["psnr_1"].get<double>() - 50);
  for (const char* f : {"metrics.json", "table.md", "trajectories.jsonl", "imagination_campus.png", "trajectories_campus_uniwm_none.png"})
    EXPECT_TRUE(std::filesystem::exists(dir_->path() / "eval" / f)) << f;
  const std::string lines = test::read_bytes(dir_->path() / "eval" / "trajectories.jsonl");
  EXPECT_EQ(std::count(lines.begin(), lines.end(), '\n'), 4);
  const auto first = nlohmann::json::parse(lines.substr(0, lines.find('\n')));
  for (const char* k : {"dataset", "trajectory", "variant", "ground_truth", "predicted", "actions", "step_seconds"})
    EXPECT_TRUE(first.contains(k)) << k;
  // Bad input fails before any long work.
  c.model = (dir_->path() / "campus").string();
  EXPECT_THROW_WITH(evaluate(c), Error, "model file 'config.json' is missing");
  c.model = (dir_->path() / "m").string();
  c.data = {(dir_->path() / "nowhere").string()};
  EXPECT_THROW_WITH(evaluate(c), Error, "not a dataset folder");
}

// Two datasets without imagination metrics: pooled rows, no imagination table; the stop
// threshold override reaches the decoder (near 0: every episode stops at once; near 1: none).
TEST_F(RolloutTest, EvaluationPoolsDatasetsAndHonoursTheStopThreshold) {
  std::filesystem::create_directory_symlink(dir_->path() / "campus", dir_->path() / "campus2");
  EvalConfig c = quick_eval("eval-pooled", 2);
  c.data.push_back((dir_->path() / "campus2").string());
  for (double threshold : {1e-6, 1.0 - 1e-6}) {
    c.decoding.stop_threshold = threshold;
    const auto m = evaluate(c);
    EXPECT_FALSE(m["campus"].contains("imagination"));
    ASSERT_TRUE(m.contains("pooled"));
    EXPECT_EQ(m["pooled"]["uniwm/none"]["episodes"], 4);
    EXPECT_DOUBLE_EQ(m["pooled"]["uniwm/none"]["stopped"].get<double>(), threshold < 0.5 ? 1.0 : 0.0);
    EXPECT_DOUBLE_EQ(m["campus"]["uniwm/none"]["stopped"].get<double>(), threshold < 0.5 ? 1.0 : 0.0);
    const double mean_sr = (m["campus"]["uniwm/none"]["sr"].get<double>() + m["campus2"]["uniwm/none"]["sr"].get<double>()) / 2;
    EXPECT_DOUBLE_EQ(m["pooled"]["uniwm/none"]["sr"].get<double>(), mean_sr);
    const std::string table = test::read_bytes(dir_->path() / "eval-pooled" / "table.md");
    EXPECT_EQ(table.find("SSIM"), std::string::npos) << table;
    EXPECT_NE(table.find("| pooled | uniwm/none | 4 |"), std::string::npos) << table;
  }
  // Every trajectory is in the test split here, so the training split holds none.
  c.training_split = true;
  EXPECT_THROW_WITH(evaluate(c), Error, "no usable trajectory to evaluate");
  c.training_split = false;
  c.decoding.stop_threshold = 1.5;
  EXPECT_THROW_WITH(evaluate(c), UsageError, "--stop-threshold");
}

// --task-steps cuts each trajectory to a task of at most that many steps: the ground truth in
// trajectories.jsonl ends at that frame, and settings.json records what produced the numbers.
TEST_F(RolloutTest, TaskStepsCutTrajectoriesAndSettingsAreRecorded) {
  EvalConfig c = quick_eval("eval-task", 2);
  c.task_steps = 2;
  c.max_steps = 3;
  c.decoding.bins = worldmodel::BinChoice::Median;
  evaluate(c);
  std::ifstream lines(dir_->path() / "eval-task" / "trajectories.jsonl");
  int rows = 0;
  for (std::string line; std::getline(lines, line); ++rows) EXPECT_EQ(nlohmann::json::parse(line)["ground_truth"].size(), 3u) << line;
  EXPECT_EQ(rows, 2);
  const auto settings = nlohmann::json::parse(test::read_bytes(dir_->path() / "eval-task" / "settings.json"));
  EXPECT_EQ(settings["task_steps"], 2);
  EXPECT_EQ(settings["max_steps"], 3);
  EXPECT_EQ(settings["bin_choice"], "median");
  EXPECT_DOUBLE_EQ(settings["stop_threshold"].get<double>(), bundle_->decoding.stop_threshold);
  c.task_steps = -1;
  EXPECT_THROW_WITH(evaluate(c), UsageError, "--task-steps");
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
  EXPECT_THROW_WITH(pair.extract(std::vector<int>{1, 2}, {0, 1}, std::vector<int>{0}), Error, "without memory");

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
  EXPECT_EQ(image_prompt(ctx, StepStrategy::Interleave, pin, bins),
            worldmodel::visualization_prompt(both.vocab, both.text, both.prompt_template, pin, bins).tokens);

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
