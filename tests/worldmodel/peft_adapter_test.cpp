// PEFT LoRA adapters: folders written as PEFT's save_pretrained writes them (by an independent
// Python writer), applied to a sharded BF16 model merged and unmerged, against the PyTorch
// reference; bad adapters fail at load naming the file and tensor; ours load back in PEFT's layout.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "tests/test_util.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/model.h"
#include "worldmodel/peft_adapter.h"
#include "worldmodel/transformer.h"
#include "small_model.h"

namespace uniwm::worldmodel {
namespace {

namespace fs = std::filesystem;

using test_models::small;

const std::string kTokens = "0,17,5,3,96,44,2,101,105,60";  // 101 and 105: rows the adapter adds

std::string python(const std::string& script) { return std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tests/worldmodel/" + script + " "; }

test::CommandResult forward(const fs::path& model, const fs::path& adapter, const fs::path& out, const std::string& extra = "") {
  return test::run_command(std::string(UNIWM_CLI) + " forward --model " + model.string() + " --adapter " + adapter.string() +
                           " --tokens " + kTokens + " --out " + out.string() + extra + " 2>&1");
}

TEST(PeftAdapter, MergedAndUnmergedMatchThePyTorchReference) {
  test::TempDir dir;
  Model::random(small(), 3, 0.3f, 0.5f).save(dir / "model", DType::BF16, 20000);
  auto r = test::run_command(python("peft_reference.py") + "make " + (dir / "model").string() + " " + (dir / "adapter").string() +
                             " 5 --rank 4 --alpha 8 --targets q_proj,k_proj,v_proj,o_proj --extra-vocab 10 --dtype BF16 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  for (const char* mode : {"", " --merge", " --incremental"}) {
    SCOPED_TRACE(std::string("mode") + mode);
    r = forward(dir / "model", dir / "adapter", dir / "logits.f32", mode);
    ASSERT_EQ(r.exit_code, 0) << r.out;
    EXPECT_EQ(fs::file_size(dir / "logits.f32"), 10u * 107 * sizeof(float));
    r = test::run_command(python("chameleon_reference.py") + (dir / "model").string() + " " + kTokens + " " +
                          (dir / "logits.f32").string() + " 1e-4 --adapter " + (dir / "adapter").string() + " 2>&1");
    EXPECT_EQ(r.exit_code, 0) << r.out;
  }
  // The adapter changes the logits (the check above is not the base model's).
  r = test::run_command(std::string(UNIWM_CLI) + " forward --model " + (dir / "model").string() + " --tokens 0,17,5 --out " +
                        (dir / "base.f32").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(test::read_bytes(dir / "base.f32").substr(0, 64), test::read_bytes(dir / "logits.f32").substr(0, 64));
}

TEST(PeftAdapter, BadAdaptersFailAtLoadNamingFileAndTensor) {
  test::TempDir dir;
  Model::random(small(), 3).save(dir / "model");
  Model::random(small(64), 3).save(dir / "other");
  const ModelConfig base = small();
  auto make = [&](const std::string& name, const fs::path& model, const std::string& args) {
    const auto r = test::run_command(python("peft_reference.py") + "make " + model.string() + " " + (dir / name).string() + " 1 " + args + " 2>&1");
    EXPECT_EQ(r.exit_code, 0) << r.out;
    return dir / name;
  };
  EXPECT_NO_THROW(PeftAdapter::load(make("good", dir / "model", ""), base));
  // Another architecture (hidden 64).
  EXPECT_THROW_WITH(PeftAdapter::load(make("other_arch", dir / "other", ""), base), Error,
                    "'base_model.model.model.layers.0.self_attn.q_proj.lora_A.weight' has shape [4, 64], expected [4, 32]");
  // Another rank than adapter_config.json says.
  const fs::path rank = make("rank", dir / "model", "--rank 4");
  auto c = read_json_file(rank / "adapter_config.json", "c");
  c["r"] = 8;
  write_json_file(rank / "adapter_config.json", c);
  EXPECT_THROW_WITH(PeftAdapter::load(rank, base), Error, "rank 8 of adapter_config.json");
  // Targets the config does not name.
  const fs::path targets = make("targets", dir / "model", "--targets q_proj,v_proj");
  c = read_json_file(targets / "adapter_config.json", "c");
  c["target_modules"] = {"q_proj"};
  write_json_file(targets / "adapter_config.json", c);
  EXPECT_THROW_WITH(PeftAdapter::load(targets, base), Error, "v_proj.lora_A.weight' is not a LoRA factor");
  c["target_modules"] = {"q_proj", "v_proj", "k_proj"};
  write_json_file(targets / "adapter_config.json", c);
  EXPECT_THROW_WITH(PeftAdapter::load(targets, base), Error, "k_proj.lora_A.weight' is missing");
  c["target_modules"] = {"q_proj", "gate_proj"};
  write_json_file(targets / "adapter_config.json", c);
  EXPECT_THROW_WITH(PeftAdapter::load(targets, base), Error, "target module 'gate_proj'");
  // Settings that would silently change the result.
  for (const auto& [key, value] : std::vector<std::pair<std::string, nlohmann::json>>{
           {"use_dora", true}, {"fan_in_fan_out", true}, {"bias", "all"}, {"peft_type", "IA3"}}) {
    const fs::path p = make("setting_" + key, dir / "model", "");
    c = read_json_file(p / "adapter_config.json", "c");
    c[key] = value;
    write_json_file(p / "adapter_config.json", c);
    EXPECT_THROW_WITH(PeftAdapter::load(p, base), Error, "adapter_config.json: field '" + key + "'");
  }
  EXPECT_THROW_WITH(PeftAdapter::load(dir / "model", base), Error, "no adapter_config.json");
  // Merging needs owned weights.
  Model mapped = Model::load(dir / "model", WeightStorage::Mapped);
  EXPECT_THROW_WITH(PeftAdapter::load(dir / "good", base).apply_to(mapped, true), Error, "mapped read-only");
}

// What we write is PEFT's layout: the reference applies our adapter as it applies PEFT's.
TEST(PeftAdapter, SavedAdaptersAreReadByTheReferenceAndBack) {
  test::TempDir dir;
  const Model model = Model::random(small(), 4, 0.3f, 0.5f);
  model.save(dir / "model");
  LoraConfig lc;
  lc.rank = 3;
  lc.alpha = 6;
  lc.targets = {"self_attn.q_proj", "self_attn.o_proj"};
  LoraAdapters lora(model.config(), lc);
  for (auto& v : lora.params().values()) v += 0.1f;  // B non-zero
  PeftAdapter::save(dir / "ours", lora, (dir / "model").string(), &model, {"lm_head.weight"});
  const auto back = PeftAdapter::load(dir / "ours", model.config());
  EXPECT_EQ(back.lora().targets(), lc.targets);
  EXPECT_TRUE(std::equal(back.lora().params().values().begin(), back.lora().params().values().end(), lora.params().values().begin()));
  ASSERT_EQ(back.saved_modules().count("lm_head.weight"), 1u);
  const auto r1 = test::run_command(std::string(UNIWM_CLI) + " forward --model " + (dir / "model").string() + " --adapter " +
                                    (dir / "ours").string() + " --tokens 0,17,5,3 --out " + (dir / "l.f32").string() + " 2>&1");
  ASSERT_EQ(r1.exit_code, 0) << r1.out;
  const auto r2 = test::run_command(python("chameleon_reference.py") + (dir / "model").string() + " 0,17,5,3 " +
                                    (dir / "l.f32").string() + " 1e-4 --adapter " + (dir / "ours").string() + " 2>&1");
  EXPECT_EQ(r2.exit_code, 0) << r2.out;
}

}  // namespace
}  // namespace uniwm::worldmodel
