// `uniwm model average`: the output is the weighted mean of its inputs tensor by tensor, loads as
// a model folder with the first input's inference files (and none of its training state), and
// folders that do not fit together are refused before anything is written, naming the folder and
// the file, field or tensor at fault.
#include "worldmodel/average_folder.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "../test_util.h"
#include "worldmodel/checkpoint.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/model.h"
#include "worldmodel/quantize_folder.h"
#include "small_model.h"

namespace uniwm::worldmodel {
namespace {

namespace fs = std::filesystem;

ModelConfig tiny(int layers = 2) { return test_models::small(32, layers); }

// A model folder as training leaves it: weights, an inference file, and training state.
fs::path trained_folder(const fs::path& dir, std::uint64_t seed, const ModelConfig& c = tiny()) {
  Model::random(c, seed).save(dir);
  test::write_bytes(dir / "tokenizer.json", "{\"model\": \"the same vocabulary\"}");
  test::write_bytes(dir / "uniwm.json", "{\"step_length\": 0.5}");
  test::write_bytes(dir / "optimizer.safetensors", "not for an average");
  write_json_file(dir / "trainer_state.json", {{"step", 1000 * static_cast<int>(seed)}, {"seed", 46}});
  return dir;
}

TEST(AverageFolders, TheOutputIsTheWeightedMeanOfEveryTensorAndLoadsAsAModel) {
  test::TempDir dir;
  const fs::path a = trained_folder(dir / "a", 1), b = trained_folder(dir / "b", 2), c = trained_folder(dir / "c", 3);
  average_folders({a, b, c}, dir / "soup", {1, 1, 2});

  const Model ma = Model::load(a), mb = Model::load(b), mc = Model::load(c), soup = Model::load(dir / "soup");
  for (const char* name : {"model.embed_tokens.weight", "model.layers.1.self_attn.k_proj.weight", "model.layers.0.input_layernorm.weight",
                           "lm_head.weight"}) {
    const auto va = ma.tensor(name), vb = mb.tensor(name), vc = mc.tensor(name), got = soup.tensor(name);
    ASSERT_EQ(got.size(), va.size()) << name;
    for (std::size_t k = 0; k < got.size(); ++k)
      ASSERT_NEAR(got[k], 0.25 * va[k] + 0.25 * vb[k] + 0.5 * vc[k], 1e-6) << name << "[" << k << "]";
  }
  EXPECT_NE(ma.tensor("lm_head.weight")[0], soup.tensor("lm_head.weight")[0]) << "the inputs differ, so must the mean from the first";
  EXPECT_EQ(test::read_bytes(dir / "soup" / "tokenizer.json"), test::read_bytes(a / "tokenizer.json"));
  EXPECT_TRUE(fs::exists(dir / "soup" / "uniwm.json"));
  EXPECT_FALSE(fs::exists(dir / "soup" / "optimizer.safetensors")) << "no training state: `uniwm train` must not resume an average";
  EXPECT_FALSE(fs::exists(dir / "soup" / "trainer_state.json"));

  const auto from = read_json_file(dir / "soup" / "averaged_from.json", "t")["averaged_from"];
  ASSERT_EQ(from.size(), 3u);
  EXPECT_EQ(from[0]["folder"], a.string());
  EXPECT_DOUBLE_EQ(from[2]["weight"].get<double>(), 0.5);
  EXPECT_EQ(from[1]["step"], 2000);

  // The command line writes the same folder; a weight count that does not fit is a usage error.
  const std::string cli = std::string(UNIWM_CLI) + " model average --in " + a.string() + " " + b.string() + " " + c.string();
  const auto r = test::run_command(cli + " --weights 1 1 2 --out " + (dir / "cli").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(test::read_bytes(dir / "cli" / "model.safetensors"), test::read_bytes(dir / "soup" / "model.safetensors"));
  const auto bad = test::run_command(cli + " --weights 1 1 --out " + (dir / "bad").string() + " 2>&1");
  EXPECT_EQ(bad.exit_code, 2) << bad.out;
  EXPECT_NE(bad.out.find("--weights"), std::string::npos) << bad.out;
  EXPECT_FALSE(fs::exists(dir / "bad"));
}

TEST(AverageFolders, KeepsEachTensorsStoredDtype) {
  test::TempDir dir;
  Model::random(tiny(), 1).save(dir / "a", DType::BF16);
  Model::random(tiny(), 2).save(dir / "b", DType::BF16);
  average_folders({dir / "a", dir / "b"}, dir / "soup");
  const Checkpoint soup(dir / "soup");
  EXPECT_EQ(soup.tensor("model.layers.0.mlp.up_proj.weight").dtype, DType::BF16);
}

TEST(AverageFolders, RefusesFoldersThatDoNotFitTogetherNamingWhatDiffers) {
  test::TempDir dir;
  const fs::path a = trained_folder(dir / "a", 1), b = trained_folder(dir / "b", 2);
  const fs::path deeper = trained_folder(dir / "deeper", 3, tiny(3));
  test::expect_error_containing([&] { average_folders({a, deeper}, dir / "out"); }, {"deeper/config.json", "num_hidden_layers"});

  const fs::path other_vocabulary = trained_folder(dir / "vocab", 4);
  test::write_bytes(other_vocabulary / "tokenizer.json", "{\"model\": \"another vocabulary\"}");
  test::expect_error_containing([&] { average_folders({a, other_vocabulary}, dir / "out"); }, {"vocab/tokenizer.json", "differs"});

  test::expect_error_containing([&] { average_folders({a}, dir / "out"); }, {"at least two"});
  test::expect_error_containing([&] { average_folders({a, b}, dir / "out", {1, 0}); }, {"weight 2"});
  test::expect_error_containing([&] { average_folders({a, b}, dir / "out", {1}); }, {"1 weights for 2"});
  test::expect_error_containing([&] { average_folders({a, dir / "none"}, dir / "out"); }, {"none", "not a model folder"});
  EXPECT_FALSE(fs::exists(dir / "out")) << "nothing is written before every check passed";

  const std::string before = test::read_bytes(a / "model.safetensors");
  test::expect_error_containing([&] { average_folders({a, b}, a); }, {"--out is the input folder"});
  EXPECT_EQ(test::read_bytes(a / "model.safetensors"), before) << "an input is never overwritten";
}

TEST(AverageFolders, RefusesATensorMissingFromOneFolderOrQuantised) {
  test::TempDir dir;
  const fs::path a = trained_folder(dir / "a", 1);
  const fs::path b = trained_folder(dir / "b", 2);
  {  // b without its lm_head
    const Checkpoint full(b);
    std::vector<TensorToWrite> kept;
    for (const auto& name : full.names())
      if (name != "lm_head.weight") kept.push_back({name, full.tensor(name).shape});
    write_checkpoint(dir / "b-cut", kept, full, DType::F32);
  }
  fs::copy_file(b / "config.json", dir / "b-cut" / "config.json");
  fs::copy_file(b / "tokenizer.json", dir / "b-cut" / "tokenizer.json");
  test::expect_error_containing([&] { average_folders({a, dir / "b-cut"}, dir / "out"); }, {"b-cut", "no tensor 'lm_head.weight'"});
  test::expect_error_containing([&] { average_folders({dir / "b-cut", a}, dir / "out"); }, {"tensor 'lm_head.weight' is not in"});

  quantize_folder(a, dir / "int8", DType::I8);
  test::expect_error_containing([&] { average_folders({dir / "int8", b}, dir / "out"); }, {"int8", "dtype I8", "quantise after averaging"});
  EXPECT_FALSE(fs::exists(dir / "out"));
}

}  // namespace
}  // namespace uniwm::worldmodel
