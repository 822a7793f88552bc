#include "worldmodel/peft_adapter.h"

#include <nlohmann/json.hpp>
#include <set>

#include "worldmodel/error.h"
#include "worldmodel/json_file.h"

namespace uniwm::worldmodel {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

const std::map<std::string, std::string> kProjections = {
    {"q_proj", "self_attn.q_proj"}, {"k_proj", "self_attn.k_proj"}, {"v_proj", "self_attn.v_proj"}, {"o_proj", "self_attn.o_proj"}};

// Settings PEFT may write that this runtime does not apply: refused rather than ignored.
void refuse_unsupported(const json& c, const std::string& where) {
  auto is_set = [&](const char* key) {
    if (!c.contains(key) || c[key].is_null()) return false;
    const json& v = c[key];
    return v.is_boolean() ? v.get<bool>() : v.is_object() || v.is_array() ? !v.empty() : v.is_string() ? v != "none" : true;
  };
  for (const char* key : {"use_dora", "fan_in_fan_out", "layers_to_transform", "rank_pattern", "alpha_pattern", "layer_replication"})
    if (is_set(key)) throw Error(where + ": field '" + std::string(key) + "' = " + c[key].dump() + " is not supported");
  if (c.contains("bias") && c["bias"] != "none") throw Error(where + ": field 'bias' = " + c["bias"].dump() + " is not supported (only \"none\")");
}

}  // namespace

bool is_peft_adapter(const fs::path& dir) { return fs::is_directory(dir) && fs::exists(dir / PeftAdapter::kConfigFile); }

PeftAdapter PeftAdapter::load(const fs::path& dir, const ModelConfig& base) {
  const fs::path config_path = dir / kConfigFile;
  const std::string where = config_path.string();
  if (!fs::exists(config_path)) throw Error(dir.string() + ": no " + std::string(kConfigFile) + " (not a PEFT adapter folder)");
  const json c = read_json_file(config_path, "adapter config");
  if (!c.is_object() || c.value("peft_type", "") != "LORA")
    throw Error(where + ": field 'peft_type' is " + (c.is_object() && c.contains("peft_type") ? c["peft_type"].dump() : "missing") +
                ", only \"LORA\" is supported");
  refuse_unsupported(c, where);
  LoraConfig lc;
  try {
    lc.rank = c.at("r").get<int>();
    lc.alpha = c.at("lora_alpha").get<float>();
    lc.rslora = c.value("use_rslora", false);
  } catch (const json::exception& e) {
    throw Error(where + ": fields 'r' and 'lora_alpha' must be numbers: " + e.what());
  }
  if (!c.contains("target_modules") || !c["target_modules"].is_array())
    throw Error(where + ": field 'target_modules' must be a list of module names (a regex string is not supported)");
  for (const auto& t : c["target_modules"]) {
    const std::string name = t.is_string() ? t.get<std::string>() : "";
    auto it = kProjections.find(name);
    if (it == kProjections.end())
      throw Error(where + ": target module '" + name + "' is not one of q_proj, k_proj, v_proj, o_proj");
    lc.targets.push_back(it->second);
  }
  std::set<std::string> whole;
  if (c.contains("modules_to_save") && c["modules_to_save"].is_array())
    for (const auto& m : c["modules_to_save"]) whole.insert(m.get<std::string>());

  auto file = std::make_shared<const SafetensorsFile>(dir / kWeightsFile);
  const std::string wfile = file->path().string();
  PeftAdapter adapter(LoraAdapters(base, lc), file);
  std::set<std::string> expected;
  for (const auto& t : adapter.lora_.params().tensors()) expected.insert(t.name);
  for (const auto& t : file->tensors()) {
    if (t.name.rfind(kPrefix, 0) != 0)
      throw Error(wfile + ": tensor '" + t.name + "' does not start with '" + kPrefix + "' (not a PEFT adapter of this model)");
    const std::string name = t.name.substr(std::string(kPrefix).size());
    if (expected.count(name)) {
      const auto& shape = adapter.lora_.params().info(name).shape;
      if (t.shape != shape)
        throw Error(wfile + ": tensor '" + t.name + "' has shape " + shape_to_string(t.shape) + ", expected " + shape_to_string(shape) +
                    " (rank " + std::to_string(lc.rank) + " of adapter_config.json, this model's sizes)");
      const auto values = file->read_f32(t.name);
      std::copy(values.begin(), values.end(), adapter.lora_.params().tensor(name).begin());
      expected.erase(name);
      continue;
    }
    const bool lm_head = name == "lm_head.weight", embedding = name == "model.embed_tokens.weight";
    if ((lm_head && whole.count("lm_head")) || embedding) {
      if (t.shape.size() != 2 || !is_floating(t.dtype))
        throw Error(wfile + ": tensor '" + t.name + "' must be a 2-D floating matrix");
      adapter.saved_.emplace(name, WeightMatrix(t.dtype, t.data.data(), t.shape[0], t.shape[1]));
      continue;
    }
    throw Error(wfile + ": tensor '" + t.name + "' is not a LoRA factor of " + c["target_modules"].dump() +
                " nor a saved module of this architecture");
  }
  if (!expected.empty())
    throw Error(wfile + ": tensor '" + std::string(kPrefix) + *expected.begin() + "' is missing (" + std::to_string(expected.size()) +
                " LoRA factors in all)");
  if (whole.count("lm_head") && !adapter.saved_.count("lm_head.weight"))
    throw Error(wfile + ": modules_to_save names lm_head but tensor '" + std::string(kPrefix) + "lm_head.weight' is missing");
  return adapter;
}

void PeftAdapter::apply_to(Model& model, bool merge) const {
  if (!saved_.empty()) model.replace_matrices(saved_, file_, file_->path().string());
  if (merge) lora_.merge_into(model);
}

void PeftAdapter::save(const fs::path& dir, const LoraAdapters& lora, const std::string& base_model, const Model* model,
                       const std::vector<std::string>& modules_to_save) {
  fs::create_directories(dir);
  json targets = json::array();
  for (const auto& t : lora.targets()) targets.push_back(t.substr(t.find('.') + 1));  // "self_attn.q_proj" -> "q_proj"
  json modules = json::array();
  SafetensorsWriter w;
  w.set_metadata("format", "pt");
  for (const auto& info : lora.params().tensors()) w.add_f32(kPrefix + info.name, info.shape, lora.params().tensor(info.name));
  for (const auto& name : modules_to_save) {
    if (!model) throw Error("PEFT save: modules_to_save needs the model");
    // Read as the forward reads it: mapped models keep their matrices where they lie.
    const WeightMatrix m = model->matrix(name);
    std::vector<float> values(static_cast<std::size_t>(m.rows() * m.cols()));
    for (Eigen::Index r = 0; r < m.rows(); ++r) m.row_to(r, values.data() + r * m.cols());
    w.add_f32(kPrefix + name, {m.rows(), m.cols()}, values);
    modules.push_back(name.substr(0, name.rfind('.')) == "model.embed_tokens" ? "embed_tokens" : name.substr(0, name.rfind('.')));
  }
  w.write(dir / kWeightsFile);
  write_json_file(dir / kConfigFile, {{"peft_type", "LORA"},
                                      {"task_type", "CAUSAL_LM"},
                                      {"base_model_name_or_path", base_model},
                                      {"r", lora.config().rank},
                                      {"lora_alpha", lora.config().alpha},
                                      {"lora_dropout", 0.0},
                                      {"target_modules", targets},
                                      {"modules_to_save", modules.empty() ? json(nullptr) : modules},
                                      {"bias", "none"},
                                      {"fan_in_fan_out", false},
                                      {"use_rslora", lora.config().rslora},
                                      {"use_dora", false},
                                      {"inference_mode", true},
                                      {"init_lora_weights", true}});
}

}  // namespace uniwm::worldmodel
