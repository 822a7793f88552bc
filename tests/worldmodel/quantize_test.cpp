// `uniwm model quantize`: a folder written again as BF16 or int8 weight-only loads as it is
// (mapped: int8 matrices with their row scales; owned: dequantised), stays near the F32 model it
// came from, and a folder whose scales do not fit its weights is refused naming both tensors.
#include "worldmodel/quantize_folder.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <utility>

#include <nlohmann/json.hpp>

#include "../test_util.h"
#include "worldmodel/checkpoint.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/logit_agreement.h"
#include "worldmodel/safetensors.h"
#include "worldmodel/transformer.h"

namespace uniwm::worldmodel {
namespace {

namespace fs = std::filesystem;

const fs::path kDefaultModel = fs::path(UNIWM_SOURCE_DIR) / "models" / "default";

// Logits of a fixed token sequence (all positions).
RowMatrix logits_of(const Model& m, int tokens) {
  std::vector<int> ids(tokens);
  for (int i = 0; i < tokens; ++i) ids[i] = (i * 7919 + 11) % m.config().vocab_size;
  KvCache cache(m.config(), tokens);
  return Transformer(m).forward(ids, cache);
}

// The share of positions where `other`'s top-1 token is one the reference rates within
// `tolerance` logits of its own best: a swap between near-tied tokens passes, a pick the
// reference rates clearly worse does not.
double near_top1_agreement(const RowMatrix& reference, const RowMatrix& other, float tolerance) {
  int near = 0;
  for (Eigen::Index t = 0; t < reference.rows(); ++t) {
    Eigen::Index b = 0;
    other.row(t).maxCoeff(&b);
    near += reference(t, b) >= reference.row(t).maxCoeff() - tolerance;
  }
  return static_cast<double>(near) / static_cast<double>(reference.rows());
}

TEST(Quantize, Int8FolderOfTheDefaultModelLoadsAsItIsAndKeepsItsPredictions) {
  test::TempDir dir;
  quantize_folder(kDefaultModel, dir / "int8", DType::I8);
  const Checkpoint ckpt(dir / "int8");
  EXPECT_EQ(ckpt.tensor("model.layers.0.mlp.up_proj.weight").dtype, DType::I8);
  EXPECT_EQ(ckpt.tensor("lm_head.weight").dtype, DType::I8);
  EXPECT_EQ(ckpt.tensor("model.layers.0.mlp.up_proj.weight_scale").dtype, DType::F32);
  EXPECT_EQ(ckpt.tensor("model.layers.0.mlp.up_proj.weight_scale").shape, (std::vector<std::int64_t>{688}));
  EXPECT_EQ(ckpt.tensor("model.norm.weight").dtype, DType::F32) << "norms stay as stored";
  EXPECT_EQ(read_json_file(dir / "int8" / "config.json", "c")["quantization_config"]["quant_method"], "uniwm_int8_weight_only");
  for (const char* f : {"tokenizer.json", "uniwm.json", "uniwm_vocabulary.json", "image_tokenizer.safetensors"})
    EXPECT_TRUE(fs::exists(dir / "int8" / f)) << f;

  const Model reference = Model::load(kDefaultModel);
  const Model mapped = Model::load(dir / "int8", WeightStorage::Mapped);
  EXPECT_EQ(mapped.matrix("model.layers.3.self_attn.q_proj.weight").dtype(), DType::I8);
  const Model owned = Model::load(dir / "int8", WeightStorage::Owned);  // dequantised to F32
  const RowMatrix want = logits_of(reference, 500), got = logits_of(mapped, 500), dequantised = logits_of(owned, 500);
  EXPECT_LT((got - dequantised).cwiseAbs().maxCoeff(), 1e-3) << "mapped int8 and owned dequantised compute the same weights";
  // Token sequences of no task: the int8 error reaches further here than on real prompts
  // (bench/dtype_accuracy: max 0.43, 99.5 % top-1 over 1,000 positions of action prompts).
  const double spread = std::sqrt((want.array() - want.mean()).square().mean());
  const double mean_error = (got - want).cwiseAbs().mean();
  EXPECT_LT(mean_error, 0.02 * spread) << "mean |logit difference| " << mean_error << ", spread " << spread;
  // On such sequences a model trained with the image codes' cross-entropy spreads its mass over
  // near-tied codes, where any rounding can swap the argmax (all positions: 0.85 for the
  // session-20 and session-23 defaults, 0.988 for session 25's, whose logits are flatter). So
  // int8's pick is judged by how the reference rates it: within 1 logit of its best, over twice
  // the largest int8 logit error bench/dtype_accuracy measured (0.43). At 0.5 the session-23
  // default's copy fell below it at 7 of 500 positions.
  const double near = near_top1_agreement(want, got, 1.0f);
  EXPECT_GE(near, 0.99) << "int8 picks near the reference's best at " << near << " of the positions; same top-1: " << top1_agreement(want, got);
}

TEST(Quantize, Bf16FolderHoldsOnlyBf16AndLoads) {
  test::TempDir dir;
  quantize_folder(kDefaultModel, dir / "bf16", DType::BF16);
  const Checkpoint ckpt(dir / "bf16");
  for (const auto& name : ckpt.names()) EXPECT_EQ(ckpt.tensor(name).dtype, DType::BF16) << name;
  const Model reference = Model::load(kDefaultModel), mapped = Model::load(dir / "bf16", WeightStorage::Mapped);
  EXPECT_GE(top1_agreement(logits_of(reference, 300), logits_of(mapped, 300)), 0.97);
  // And back to int8 from BF16: the input's dtype does not matter.
  quantize_folder(dir / "bf16", dir / "int8", DType::I8);
  EXPECT_EQ(Checkpoint(dir / "int8").tensor("lm_head.weight").dtype, DType::I8);
}

// Rewrites one tensor of a one-file folder with `edit` applied to a copy of its bytes.
void rewrite(const fs::path& folder, const std::string& victim, const std::function<void(SafetensorsWriter&, const TensorInfo&)>& edit) {
  std::vector<std::pair<std::string, std::vector<std::byte>>> keep;
  SafetensorsWriter w;
  {
    const SafetensorsFile f(folder / "model.safetensors");
    for (const auto& t : f.tensors()) {
      if (t.name == victim) edit(w, t);
      else w.add(t.name, t.dtype, t.shape, t.data);
    }
  }
  w.write(folder / "model.safetensors");
}

TEST(Quantize, ScalesThatDoNotFitTheirWeightsAreRefusedNamingBothTensors) {
  test::TempDir dir;
  ModelConfig c;
  c.vocab_size = 50;
  c.hidden_size = 32;
  c.intermediate_size = 48;
  c.num_hidden_layers = 1;
  c.num_attention_heads = 4;
  c.num_key_value_heads = 4;
  Model::random(c, 3).save(dir / "f32");
  quantize_folder(dir / "f32", dir / "good", DType::I8);
  const std::string scales = "model.layers.0.self_attn.k_proj.weight_scale";
  auto broken = [&](const std::string& name, auto edit) {
    fs::copy(dir / "good", dir / name, fs::copy_options::recursive);
    rewrite(dir / name, scales, edit);
    return dir / name;
  };
  for (auto storage : {WeightStorage::Mapped, WeightStorage::Owned}) {
    const auto shape = broken("shape" + std::to_string(int(storage)), [](SafetensorsWriter& w, const TensorInfo& t) {
      w.add(t.name, t.dtype, {16}, t.data.first(16 * 4));
    });
    EXPECT_THROW_WITH(Model::load(shape, storage), Error, "scales '" + scales + "' do not match the 32 rows of 'model.layers.0.self_attn.k_proj.weight'");
    const auto negative = broken("negative" + std::to_string(int(storage)), [](SafetensorsWriter& w, const TensorInfo& t) {
      std::vector<float> v(32, -1.0f);
      w.add_f32(t.name, t.shape, v, DType::F32);
    });
    EXPECT_THROW_WITH(Model::load(negative, storage), Error, "not a positive finite scale");
    const auto missing = broken("missing" + std::to_string(int(storage)), [](SafetensorsWriter&, const TensorInfo&) {});
    EXPECT_THROW_WITH(Model::load(missing, storage), Error, "has no scales '" + scales + "'");
  }
  EXPECT_THROW_WITH(quantize_folder(dir / "f32", dir / "f32", DType::I8), Error, "is the input folder");
  EXPECT_THROW_WITH(quantize_folder(dir / "nothing", dir / "x", DType::I8), Error, "no config.json");

  // The command line: the same folder as the library writes.
  const auto r = test::run_command(std::string(UNIWM_CLI) + " model quantize --in " + (dir / "f32").string() + " --out " +
                                   (dir / "cli").string() + " --dtype int8 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(test::read_bytes(dir / "cli" / "model.safetensors"), test::read_bytes(dir / "good" / "model.safetensors"));
}

}  // namespace
}  // namespace uniwm::worldmodel
