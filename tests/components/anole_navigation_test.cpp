// An official UniWM model end to end: a tiny random Hugging Face Anole folder (sharded BF16,
// vocabulary_map, Chameleon tokenizer.json, VQGAN at 448 px) with a PEFT LoRA adapter written
// by an independent Python writer (resized embedding for the 1554 bin tokens, lm_head saved
// whole, both made to open an image at once in the visualisation substep), navigated by `uniwm navigate` in process (unmerged and merged) and through the nodes
// (uniwm-tokenizer --official-frames, uniwm-backbone --adapter, uniwm-memory): the same
// trajectories, actions and imagined codes.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "../test_util.h"
#include "episodes.h"
#include "node_process.h"

namespace uniwm::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

const std::string kNodes = UNIWM_NODE_DIR;
const std::string kProfiles = std::string(UNIWM_SOURCE_DIR) + "/deploy/fastdds/loopback.xml";

// 448 px through five levels: 28 x 28 = 784 codes per view, as the official UniWM.
json tiny_anole_config() {
  return {{"vocab_size", 1200},        {"hidden_size", 64},          {"intermediate_size", 128},
          {"num_hidden_layers", 2},    {"num_attention_heads", 4},   {"num_key_value_heads", 4},
          {"max_position_embeddings", 8192},
          {"vq_config",
           {{"embed_dim", 8}, {"num_embeddings", 64}, {"latent_channels", 32}, {"base_channels", 32},
            {"channel_multiplier", {1, 1, 1, 1, 1}}, {"num_res_blocks", 1}, {"attn_resolutions", json::array()},
            {"resolution", 448}}}};
}

// A base Anole folder (no bin tokens: an adapter or a fine-tune adds them) and a dataset.
void write_base_and_data(const fs::path& dir) {
  write_bytes(dir / "config.json", tiny_anole_config().dump());
  const std::string cli = UNIWM_CLI;
  for (const std::string& cmd : {cli + " model init --layout anole --config " + (dir / "config.json").string() + " --out " +
                                     (dir / "anole").string() + " --shard-mb 1 --seed 3",
                                 cli + " sim generate --style office --trajectories 2 --seed 5 --out " + (dir / "office").string()}) {
    const auto r = run_command(cmd + " 2>&1");
    ASSERT_EQ(r.exit_code, 0) << cmd << "\n" << r.out;
  }
}

class AnoleNavigation : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    write_base_and_data(dir_->path());
    const std::string cli = UNIWM_CLI;
    for (const std::string& cmd :
         {std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tests/worldmodel/peft_reference.py make " + base().string() + " " +
              adapter().string() + " 7 --rank 4 --extra-vocab 1554 --dtype BF16 --opens-images",
          // The reference: in process, the adapter unmerged over the mapped BF16 weights.
          cli + navigate_args(reference()) + " --adapter " + adapter().string()}) {
      const auto r = run_command(cmd + " 2>&1");
      ASSERT_EQ(r.exit_code, 0) << cmd << "\n" << r.out;
    }
  }
  static void TearDownTestSuite() { delete dir_; }
  void TearDown() override { run_command("/usr/bin/fastdds shm clean > /dev/null 2>&1"); }

  static fs::path base() { return dir_->path() / "anole"; }
  static fs::path adapter() { return dir_->path() / "adapter"; }
  static fs::path data() { return dir_->path() / "office"; }
  static fs::path reference() { return dir_->path() / "reference"; }
  static std::string navigate_args(const fs::path& out) {
    return " navigate --model " + base().string() + " --data " + data().string() + " --out " + out.string() +
           " --max-episodes 1 --max-steps 2 --memory intra+cross --closed-loop false --image-episodes 0 --test-fraction 1 --threads 1";
  }
  // Starts the tokenizer, backbone (with the adapter) and memory nodes of base() on `domain`,
  // logs and memory log under `work`; returns what points `uniwm navigate --remote` at them.
  static std::string start_nodes(const fs::path& work, int domain, const std::vector<std::string>& memory_extra,
                                 std::vector<std::unique_ptr<NodeProcess>>& nodes) {
    const std::vector<std::string> dds = {"--domain", std::to_string(domain), "--profiles", kProfiles};
    auto start = [&](const std::string& node, std::vector<std::string> args) {
      std::vector<std::string> argv = {kNodes + "/uniwm-" + node, "--model", base().string()};
      argv.insert(argv.end(), args.begin(), args.end());
      argv.insert(argv.end(), dds.begin(), dds.end());
      nodes.push_back(std::make_unique<NodeProcess>(argv, work / (node + ".log")));
      EXPECT_TRUE(nodes.back()->wait_for_output("serving", std::chrono::seconds(30))) << nodes.back()->output();
    };
    start("tokenizer", {"--official-frames", "--threads", "1"});  // the planner's thread count: bit-identical views
    // Its weights copied into huge pages (--resident-weights), the in-process reference's mapped: the same bits.
    start("backbone", {"--threads", "1", "--adapter", adapter().string(), "--resident-weights"});
    std::vector<std::string> memory = {"--log", (work / "memory.log").string()};
    memory.insert(memory.end(), memory_extra.begin(), memory_extra.end());
    start("memory", memory);
    std::string args = " --remote --discovery-timeout 20";
    for (const auto& a : dds) args += " " + a;
    return args;
  }
  static TempDir* dir_;
};

TempDir* AnoleNavigation::dir_ = nullptr;

TEST_F(AnoleNavigation, FollowsTheOfficialConventionsAndMergedEqualsUnmerged) {
  const auto eps = episodes_of(reference());
  ASSERT_EQ(eps.size(), 1u);
  ASSERT_FALSE(eps[0]["actions"].empty());
  // The official conventions: 784 codes per imagined view (the adapter makes the random model
  // open its image at once, as a trained one does), none after the last step's action, actions
  // read from the model's text.
  const auto& imagined = eps[0]["imagined"];
  ASSERT_EQ(imagined.size(), eps[0]["actions"].size());
  ASSERT_GE(imagined.size(), 1u);
  for (std::size_t i = 0; i + 1 < imagined.size(); ++i) EXPECT_EQ(imagined[i].size(), 784u) << i;
  if (eps[0]["stopped"] == false) {
    EXPECT_TRUE(imagined.back().empty());
  }
  EXPECT_FALSE(eps[0].contains("view_failed"));
  for (const auto& a : eps[0]["actions"]) EXPECT_EQ(a.size(), 3u);
  TempDir work;
  const auto merged = run_command(std::string(UNIWM_CLI) + navigate_args(work.path() / "merged") + " --adapter " + adapter().string() +
                                  " --merge 2>&1");
  ASSERT_EQ(merged.exit_code, 0) << merged.out;
  EXPECT_EQ(episodes_of(work.path() / "merged"), eps);
}

TEST_F(AnoleNavigation, ThroughTheNodesEqualsInProcess) {
  TempDir work;
  std::vector<std::unique_ptr<NodeProcess>> nodes;
  const std::string remote_args = start_nodes(work.path(), unique_domain(40), {}, nodes);
  const auto remote = run_command(std::string(UNIWM_CLI) + navigate_args(work.path() / "remote") + " --adapter " + adapter().string() +
                                  remote_args + " 2>&1");
  ASSERT_EQ(remote.exit_code, 0) << remote.out;
  EXPECT_EQ(episodes_of(work.path() / "remote"), episodes_of(reference()));
}

// The published code's memory quirks (--memory-published-quirks): a navigation of their own,
// the same in process and through the nodes (the backbone told so in every extract and generate).
TEST_F(AnoleNavigation, PublishedMemoryQuirksChangeTheRunAndTheNodesFollowThem) {
  TempDir work;
  const std::string quirks = " --adapter " + adapter().string() + " --memory-published-quirks true";
  const auto local = run_command(std::string(UNIWM_CLI) + navigate_args(work.path() / "local") + quirks + " 2>&1");
  ASSERT_EQ(local.exit_code, 0) << local.out;
  EXPECT_NE(episodes_of(work.path() / "local"), episodes_of(reference())) << "the quirks changed nothing";
  std::vector<std::unique_ptr<NodeProcess>> nodes;
  const std::string remote_args = start_nodes(work.path(), unique_domain(41), {"--memory-published-quirks", "true"}, nodes);
  const auto remote = run_command(std::string(UNIWM_CLI) + navigate_args(work.path() / "remote") + quirks + remote_args + " 2>&1");
  ASSERT_EQ(remote.exit_code, 0) << remote.out;
  EXPECT_EQ(episodes_of(work.path() / "remote"), episodes_of(work.path() / "local"));
  // Quirks without the query replacement they belong to are refused, naming the field.
  const auto bad = run_command(std::string(UNIWM_CLI) + navigate_args(work.path() / "bad") + quirks + " --memory-replace-queries false 2>&1");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.out.find("published_quirks"), std::string::npos) << bad.out;
}

// `uniwm train` fine-tunes the Anole folder as the official code does (LoRA on q/k/v/o_proj and
// lm_head whole, the bin tokens' rows added, the official prompts and labels) and writes a PEFT
// adapter: an independent reader (peft_reference.py + chameleon_reference.py) gives the logits
// that `uniwm forward --adapter` gives, and a longer run continues it.
TEST(AnoleFineTuning, LoraWritesAPeftAdapterThatAnIndependentReaderRunsAndALongerRunContinues) {
  TempDir work;
  write_base_and_data(work.path());
  const fs::path base = work.path() / "anole", out = work.path() / "tuned";
  json c = {{"data", {(work.path() / "office").string()}}, {"test_fraction", 0.0}, {"init_from", base.string()}, {"out", out.string()},
            {"lora", {{"rank", 4}, {"alpha", 8.0}, {"adapt_o_proj", true}}}, {"optimizer", {{"lr", 0.01}}},
            {"steps", 1}, {"batch", 2}, {"checkpoint_every", 1}, {"seed", 3}, {"threads", 2}};
  write_bytes(work.path() / "train.json", c.dump());
  const std::string cli = UNIWM_CLI;
  auto r = run_command(cli + " train --config " + (work.path() / "train.json").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const json adapter_config = json::parse(read_bytes(out / "adapter_config.json"));
  EXPECT_EQ(adapter_config["peft_type"], "LORA");
  EXPECT_EQ(adapter_config["r"], 4);
  EXPECT_EQ(adapter_config["target_modules"], json({"q_proj", "k_proj", "v_proj", "o_proj"}));
  EXPECT_NE(adapter_config["modules_to_save"].dump().find("lm_head"), std::string::npos);
  const json state = json::parse(read_bytes(out / "trainer_state.json"));
  EXPECT_EQ(state["step"], 1);

  // The PEFT layout, read by the independent Python reader, gives our logits.
  const std::string tokens = "0,1300,1500,2000,1200,2753,5,900";
  r = run_command(cli + " forward --model " + base.string() + " --adapter " + out.string() + " --tokens " + tokens + " --out " +
                  (work.path() / "logits.f32").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  r = run_command(std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tests/worldmodel/chameleon_reference.py " + base.string() + " " +
                  tokens + " " + (work.path() / "logits.f32").string() + " 1e-4 --adapter " + out.string() + " 2>&1");
  EXPECT_EQ(r.exit_code, 0) << r.out;

  // A longer run continues from the checkpoint (the adapter, lm_head and both optimizers).
  const std::string first_weights = read_bytes(out / "adapter_model.safetensors");
  c["steps"] = 2;
  write_bytes(work.path() / "train.json", c.dump());
  r = run_command(cli + " train --config " + (work.path() / "train.json").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(json::parse(read_bytes(out / "trainer_state.json"))["step"], 2);
  EXPECT_NE(read_bytes(out / "adapter_model.safetensors"), first_weights);
}

TEST_F(AnoleNavigation, ABaseFolderWithoutTheAdapterOrAPlainFolderForOfficialFramesFailsClearly) {
  TempDir work;
  const auto r = run_command(std::string(UNIWM_CLI) + navigate_args(work.path() / "x") + " 2>&1");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("no room for the bin tokens"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("--adapter"), std::string::npos) << r.out;
  // --official-frames needs an Anole folder: one line, exit 2 (a usage error).
  const auto t = run_command(kNodes + "/uniwm-tokenizer --model " + std::string(UNIWM_SOURCE_DIR) + "/models/default --official-frames 2>&1");
  EXPECT_EQ(t.exit_code, 2) << t.out;
  EXPECT_NE(t.out.find("--official-frames needs a Hugging Face Chameleon/Anole folder"), std::string::npos) << t.out;
}

}  // namespace
}  // namespace uniwm::test
