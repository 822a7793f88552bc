// `uniwm model init --layout anole`: a small random folder in exactly Anole's layout, which
// every reader of this project (mapped model, VQGAN, vocabulary_map, tokenizer.json) and
// Hugging Face's own tokenizers and the PyTorch reference accept.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/test_util.h"
#include "tests/worldmodel/hf_tokenizers.h"
#include "worldmodel/anole_layout.h"
#include "worldmodel/bpe_tokenizer.h"
#include "worldmodel/chameleon_vocabulary_map.h"
#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/model.h"

namespace uniwm::worldmodel {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

json tiny_anole_config() {
  return {{"vocab_size", 1200},
          {"hidden_size", 64},
          {"intermediate_size", 128},
          {"num_hidden_layers", 2},
          {"num_attention_heads", 4},
          {"num_key_value_heads", 4},
          {"max_position_embeddings", 512},
          {"vq_config",
           {{"embed_dim", 16}, {"num_embeddings", 96}, {"latent_channels", 32}, {"base_channels", 32},
            {"channel_multiplier", {1, 2, 2}}, {"num_res_blocks", 1}, {"attn_resolutions", json::array()},
            {"resolution", 64}}}};
}

TEST(AnoleLayout, ModelInitWritesAFolderEveryReaderAccepts) {
  test::TempDir dir;
  write_json_file(dir / "config.json", tiny_anole_config());
  const fs::path model = dir / "anole";
  auto r = test::run_command(std::string(UNIWM_CLI) + " model init --layout anole --config " + (dir / "config.json").string() +
                             " --out " + model.string() + " --shard-mb 0.2 --image-size 64 --seed 4 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  for (const char* f : {"config.json", "tokenizer.json", "preprocessor_config.json", "model.safetensors.index.json"})
    EXPECT_TRUE(fs::exists(model / f)) << f;
  const auto index = read_json_file(model / "model.safetensors.index.json", "index");
  std::set<std::string> shards;
  for (auto it = index["weight_map"].begin(); it != index["weight_map"].end(); ++it) shards.insert(it.value().get<std::string>());
  EXPECT_GE(shards.size(), 2u);
  EXPECT_TRUE(index["weight_map"].contains("model.vqmodel.quantize.embedding.weight"));
  EXPECT_TRUE(index["weight_map"].contains("lm_head.weight"));

  // The language model, mapped in BF16.
  const Model m = Model::load(model, WeightStorage::Mapped);
  EXPECT_EQ(m.config().vocab_size, 1200);
  EXPECT_EQ(m.matrix("model.layers.1.self_attn.q_proj.weight").dtype(), DType::BF16);
  // The VQGAN from the same folder.
  const auto vqgan = load_image_tokenizer(model);
  EXPECT_EQ(vqgan->kind(), "chameleon_vqgan");
  EXPECT_EQ(vqgan->tokens_per_image(), 256);
  EXPECT_EQ(vqgan->encode(cv::Mat(48, 64, CV_8UC3, cv::Scalar(10, 80, 200))).size(), 256u);
  // Anole's id layout, read back by name.
  const auto map = ChameleonVocabularyMap::load(model, 96);
  EXPECT_EQ(map.image_id(0), 4);
  EXPECT_EQ(map.image_id(95), 99);
  EXPECT_EQ(map.id_of("<eoss>"), 100);
  EXPECT_EQ(map.id_of("<racm3:break>"), 101);
  EXPECT_EQ(map.id_of("<reserved08706>"), 96 + 518);
  EXPECT_EQ(map.id_of("<image>"), 96 + 519);
  EXPECT_EQ(map.size(), 1200);
  const auto tok = BpeTokenizer::load(model / "tokenizer.json");
  EXPECT_EQ(tok.vocab_size(), 1200);
  EXPECT_EQ(tok.encode("<racm3:break>"), std::vector<int>{101});
  EXPECT_EQ(tok.encode("<s>"), std::vector<int>{0});
  const std::string text = "You are a navigation agent. Move by dx: 0.25<reserved08706>";
  EXPECT_EQ(tok.decode(tok.encode(text)), text);

  // Hugging Face tokenizers reads the same ids.
  if (test::have_hf_tokenizers()) {
    const std::string other = "<racm3:break><eoss> 2026 turns left!";
    std::string error;
    const auto theirs = test::hf_encode(model / "tokenizer.json", {text, other}, dir, error);
    ASSERT_TRUE(theirs) << error;
    EXPECT_EQ((*theirs)[0], tok.encode(text));
    EXPECT_EQ((*theirs)[1], tok.encode(other));
  }

  // uniwm forward on the folder agrees with the PyTorch reference.
  const std::string tokens = "0,101,4,50,99,100,700,800,614";
  r = test::run_command(std::string(UNIWM_CLI) + " forward --model " + model.string() + " --tokens " + tokens + " --out " +
                        (dir / "logits.f32").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  r = test::run_command(std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tests/worldmodel/chameleon_reference.py " +
                        model.string() + " " + tokens + " " + (dir / "logits.f32").string() + " 1e-4 2>&1");
  EXPECT_EQ(r.exit_code, 0) << r.out;
}

TEST(AnoleLayout, RefusesAVocabularyTooSmallForTheLayout) {
  test::TempDir dir;
  json c = tiny_anole_config();
  c["vocab_size"] = 700;
  EXPECT_THROW_WITH(write_anole_folder(dir / "x", c, {}), Error, "field 'vocab_size' 700 cannot hold");
  EXPECT_FALSE(fs::exists(dir / "x" / "config.json"));
}

}  // namespace
}  // namespace uniwm::worldmodel
