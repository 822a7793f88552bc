#pragma once
// The rollout and evaluation tests' shared parts: components that record the calls the rollout
// makes, and a tiny model trained on a generated campus dataset.
#include <gtest/gtest.h>

#include "../test_util.h"
#include "planner/evaluation.h"
#include "planner/local_components.h"
#include "planner/rollout.h"
#include "planner/trainer.h"
#include "sim/generator.h"

namespace uniwm::planner {

// Records the calls the rollout makes, forwarding to the real in-process components.
struct Recorder {
  std::vector<std::string> calls;
  std::vector<std::string> generated;               // the calls of generate alone, as in calls
  std::vector<std::vector<int>> prompts, outputs;  // ... and their prompts and outputs
};

class RecordingBackbone final : public Backbone {
 public:
  RecordingBackbone(Backbone& inner, Recorder& r) : inner_(inner), r_(r) {}
  std::vector<worldmodel::LayerKv> extract(std::span<const int> p, worldmodel::Segment s, std::span<const int> l, bool quirks) override {
    r_.calls.push_back("extract");
    return inner_.extract(p, s, l, quirks);
  }
  std::vector<int> generate(std::span<const int> p, Role role, const worldmodel::DecodingSettings& sp,
                            const worldmodel::AttentionMemory* m) override {
    r_.calls.push_back(std::string(role == Role::Action ? "action" : "image") + (m ? "+memory" : ""));
    r_.generated.push_back(r_.calls.back());
    r_.prompts.emplace_back(p.begin(), p.end());
    r_.outputs.push_back(inner_.generate(p, role, sp, m));
    return r_.outputs.back();
  }
  void use_prefix_handle(std::uint64_t h) override { inner_.use_prefix_handle(h); }
  void release_prefix_handle(std::uint64_t h) override { inner_.release_prefix_handle(h); }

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
  // A rollout of the fixture model with its memory settings, sampled at temperature 1 (the
  // untrained model decoded greedily would not move).
  static RolloutConfig sampled_rollout(int steps) {
    RolloutConfig rc;
    rc.max_steps = steps;
    rc.memory_config = bundle_->memory;
    rc.decoding.sampling.temperature = 1.0f;
    rc.decoding.sampling.seed = 5;
    return rc;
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
  static inline test::TempDir* dir_ = nullptr;
  static inline ModelBundle* bundle_ = nullptr;
};

inline bool same_bytes_of(const std::filesystem::path& a, const std::filesystem::path& b) { return test::read_bytes(a) == test::read_bytes(b); }

}  // namespace uniwm::planner
