#include "planner/trainer.h"

#include <gtest/gtest.h>

#include "../test_util.h"
#include "planner/action_prompt.h"
#include "sim/generator.h"
#include "worldmodel/error.h"

namespace uniwm::planner {
namespace fs = std::filesystem;
namespace {

// Two tiny generated datasets shared by the tests of this file.
class TrainerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    for (sim::Style s : {sim::Style::Corridor, sim::Style::Park}) {
      sim::GenerateConfig g;
      g.style = s;
      g.trajectories = 6;
      g.seed = 4;
      sim::generate_dataset(g, dir_->path() / sim::style_name(s));
    }
  }
  static void TearDownTestSuite() { delete dir_; }
  static nlohmann::json config(const std::string& out, int steps) {
    return {{"data", {(dir_->path() / "corridor").string(), (dir_->path() / "park").string()}},
            {"out", (dir_->path() / out).string()},
            {"tokenizer", {{"codebook_size", 32}, {"kmeans_iterations", 3}}},
            {"model", {{"hidden_size", 32}, {"intermediate_size", 48}, {"num_hidden_layers", 2}, {"num_attention_heads", 2}}},
            {"steps", steps},
            {"batch", 2},
            {"checkpoint_every", 2},
            {"seed", 9},
            {"threads", 1}};
  }
  static test::TempDir* dir_;
};
test::TempDir* TrainerTest::dir_ = nullptr;

bool same_bytes(const fs::path& a, const fs::path& b) { return test::read_bytes(a) == test::read_bytes(b); }

TEST_F(TrainerTest, SameSeedSameModelAndResumeContinuesExactly) {
  train(TrainConfig::from_json(config("a", 4), "a"));
  train(TrainConfig::from_json(config("b", 4), "b"));
  EXPECT_TRUE(same_bytes(dir_->path() / "a" / "model.safetensors", dir_->path() / "b" / "model.safetensors"));
  // Killed during step 3 (after the step-2 checkpoint), then resumed: the same bytes at step 4.
  struct Killed {};
  EXPECT_THROW(train(TrainConfig::from_json(config("c", 4), "c"),
                     [](const TrainProgress& p) {
                       if (p.step == 3) throw Killed{};
                     }),
               Killed);
  train(TrainConfig::from_json(config("c", 4), "c"));
  EXPECT_TRUE(same_bytes(dir_->path() / "a" / "model.safetensors", dir_->path() / "c" / "model.safetensors"));
  EXPECT_TRUE(same_bytes(dir_->path() / "a" / "optimizer.safetensors", dir_->path() / "c" / "optimizer.safetensors"));
  // The folder is a complete model: it loads, and its parts agree.
  const ModelBundle m = ModelBundle::load(dir_->path() / "a");
  EXPECT_EQ(m.model->config().vocab_size, m.vocab.size());
  EXPECT_EQ(m.images->codebook_size(), 32);
  EXPECT_EQ(m.memory.layers, (std::vector<int>{0, 1}));
  EXPECT_DOUBLE_EQ(m.step_length, 0.5);
}

TEST_F(TrainerTest, TrainingLowersBothLosses) {
  auto c = config("d", 40);
  c["batch"] = 6;
  c["checkpoint_every"] = 100;
  c["optimizer"] = {{"lr", 0.003}};
  std::vector<TrainProgress> seen;
  train(TrainConfig::from_json(c, "d"), [&](const TrainProgress& p) { seen.push_back(p); });
  ASSERT_EQ(seen.size(), 40u);
  auto mean = [&](int from, int to, bool world) {
    double s = 0;
    for (int i = from; i < to; ++i) s += world ? seen[i].world_loss : seen[i].plan_loss;
    return s / (to - from);
  };
  EXPECT_LT(mean(30, 40, false), 0.9 * mean(0, 10, false));
  EXPECT_LT(mean(30, 40, true), mean(0, 10, true));
}

TEST_F(TrainerTest, PromptsHaveThePaperOrderAndTheCurrentSpan) {
  train(TrainConfig::from_json(config("e", 1), "e"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "e");
  const auto eps = dataset::load_episodes(dir_->path() / "park");
  CodeCache codes(*m.images);
  const auto in = prompt_inputs(codes, eps[0], 0, eps[0].steps(), 2);
  for (auto t : {worldmodel::PromptTemplate::Compact, worldmodel::PromptTemplate::Paper}) {
    const auto p = action_prompt(m.vocab, m.text, t, in);
    EXPECT_EQ(p.tokens.front(), m.vocab.bos());
    EXPECT_EQ(p.tokens.back(), m.vocab.end_of_turn());
    int images = 0;
    for (int id : p.tokens) images += id == m.vocab.begin_image();
    EXPECT_EQ(images, 3);
    ASSERT_EQ(p.current_span.size, 64);
    EXPECT_EQ(p.tokens[p.current_span.offset - 1], m.vocab.begin_image());
    EXPECT_EQ(p.tokens[p.current_span.offset + 64], m.vocab.end_image());
    for (int k = 0; k < 64; ++k) EXPECT_EQ(m.vocab.image_code(p.tokens[p.current_span.offset + k]), in.current[k]);
  }
  const auto sample = dataset::planner_samples(eps[0])[1];
  const auto seq = planner_sequence(m, codes, sample, LossWeights{});
  ASSERT_EQ(seq.loss.restricted.size(), 3u);
  // The first action token also learns Stop-versus-move over the whole vocabulary.
  ASSERT_EQ(seq.loss.cross_entropy.size(), 1u);
  EXPECT_EQ(seq.loss.cross_entropy[0].targets[0].target, seq.tokens[seq.tokens.size() - 3]);
  EXPECT_EQ(seq.loss.cross_entropy[0].targets[0].position, static_cast<int>(seq.tokens.size()) - 4);
  LossWeights paper_only;
  paper_only.stop_decision = 0.0f;
  EXPECT_TRUE(planner_sequence(m, codes, sample, paper_only).loss.cross_entropy.empty());
  EXPECT_EQ(m.vocab.action_bin(seq.tokens.back()).dim, 2);
  const auto stop = planner_sequence(m, codes, dataset::planner_samples(eps[0]).back(), LossWeights{});
  EXPECT_EQ(stop.tokens.back(), m.vocab.stop());
}

TEST_F(TrainerTest, BadConfigsFailBeforeAnyWork) {
  auto c = config("f", 1);
  c["stepz"] = 3;
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "unknown field 'stepz'");
  c = config("f", 1);
  c["data"] = {(dir_->path() / "nothing").string()};
  EXPECT_THROW_WITH(train(TrainConfig::from_json(c, "cfg.json")), Error, "not a dataset folder");
  c = config("f", 1);
  c["model"].erase("hidden_size");
  EXPECT_THROW_WITH(train(TrainConfig::from_json(c, "cfg.json")), Error, "'model.hidden_size' is missing");
  c = config("f", 1);
  c["lora"] = {{"rank", 2}};
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "init_from");
  EXPECT_THROW_WITH(ModelBundle::load(dir_->path() / "corridor"), Error, "model file 'config.json' is missing");
}

TEST_F(TrainerTest, LoraFineTuningExportsAMergedModel) {
  train(TrainConfig::from_json(config("base", 2), "base"));
  auto c = config("lora", 3);
  c["init_from"] = (dir_->path() / "base").string();
  c["lora"] = {{"rank", 2}, {"alpha", 4.0}};
  c["optimizer"] = {{"lr", 0.01}};
  train(TrainConfig::from_json(c, "lora"));
  EXPECT_TRUE(fs::exists(dir_->path() / "lora" / "adapter_model.safetensors"));
  const ModelBundle base = ModelBundle::load(dir_->path() / "base"), tuned = ModelBundle::load(dir_->path() / "lora");
  // Only the adapted projections changed.
  const auto& bw = base.model->weights();
  const auto& tw = tuned.model->weights();
  EXPECT_FALSE(std::equal(bw.tensor("model.layers.0.self_attn.q_proj.weight").begin(), bw.tensor("model.layers.0.self_attn.q_proj.weight").end(),
                          tw.tensor("model.layers.0.self_attn.q_proj.weight").begin()));
  EXPECT_TRUE(std::equal(bw.tensor("model.layers.0.mlp.up_proj.weight").begin(), bw.tensor("model.layers.0.mlp.up_proj.weight").end(),
                         tw.tensor("model.layers.0.mlp.up_proj.weight").begin()));
}

}  // namespace
}  // namespace uniwm::planner
