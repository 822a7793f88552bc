#include "worldmodel/lora.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "worldmodel/error.h"
#include "worldmodel/safetensors.h"

namespace uniwm::worldmodel {

LoraAdapters::LoraAdapters(const ModelConfig& model, LoraConfig config) : config_(config), layers_(model.num_hidden_layers) {
  if (config_.rank <= 0) throw Error("LoRA rank must be positive");
  targets_ = config_.targets;
  if (targets_.empty()) {
    targets_ = {"self_attn.q_proj", "self_attn.k_proj", "self_attn.v_proj"};
    if (config_.adapt_o_proj) targets_.push_back("self_attn.o_proj");
  }
  for (const auto& t : targets_)
    if (t != "self_attn.q_proj" && t != "self_attn.k_proj" && t != "self_attn.v_proj" && t != "self_attn.o_proj")
      throw Error("LoRA target '" + t + "' is not an attention projection (q_proj, k_proj, v_proj, o_proj)");
  const std::int64_t H = model.hidden_size, KV = model.kv_dim(), r = config_.rank;
  for (int l = 0; l < layers_; ++l) {
    for (const auto& t : targets_) {
      const std::int64_t out = (t == "self_attn.k_proj" || t == "self_attn.v_proj") ? KV : H;
      params_.declare(a_name(l, t), {r, H});
      params_.declare(b_name(l, t), {out, r});
    }
  }
  params_.allocate();
  // A ~ U(-1/sqrt(in), 1/sqrt(in)) (the PEFT default's scale), B = 0.
  std::mt19937_64 rng(config_.seed);
  std::uniform_real_distribution<float> u(-1.0f / std::sqrt(static_cast<float>(H)), 1.0f / std::sqrt(static_cast<float>(H)));
  for (const auto& info : params_.tensors())
    if (info.name.find("lora_A") != std::string::npos)
      for (auto& v : params_.tensor(info.name)) v = u(rng);
}

float LoraAdapters::scale() const {
  return config_.rslora ? config_.alpha / std::sqrt(static_cast<float>(config_.rank)) : config_.alpha / static_cast<float>(config_.rank);
}

bool LoraAdapters::adapts(int layer, const std::string& projection) const {
  return layer >= 0 && layer < layers_ && std::find(targets_.begin(), targets_.end(), projection) != targets_.end();
}

std::string LoraAdapters::a_name(int layer, const std::string& projection) {
  return layer_tensor(layer, projection + ".lora_A.weight");
}

std::string LoraAdapters::b_name(int layer, const std::string& projection) {
  return layer_tensor(layer, projection + ".lora_B.weight");
}

void LoraAdapters::merge_into(Model& model) const {
  for (int l = 0; l < layers_; ++l)
    for (const auto& t : targets_) {
      auto w = model.weights().matrix(layer_tensor(l, t + ".weight"));
      w.noalias() += scale() * (params_.matrix(b_name(l, t)) * params_.matrix(a_name(l, t)));
    }
}

void LoraAdapters::save(const std::filesystem::path& path) const {
  SafetensorsWriter w;
  w.set_metadata("uniwm.adapter", "lora");
  w.set_metadata("rank", std::to_string(config_.rank));
  w.set_metadata("alpha", std::to_string(config_.alpha));
  w.set_metadata("adapt_o_proj", config_.adapt_o_proj ? "true" : "false");
  for (const auto& info : params_.tensors()) w.add_f32(info.name, info.shape, params_.tensor(info.name));
  w.write(path);
}

LoraAdapters LoraAdapters::load(const std::filesystem::path& path, const ModelConfig& model) {
  const SafetensorsFile f(path);
  auto meta = [&](const char* key) {
    auto it = f.metadata().find(key);
    if (it == f.metadata().end()) throw Error(path.string() + ": metadata field '" + key + "' is missing");
    return it->second;
  };
  LoraConfig c;
  try {
    c.rank = std::stoi(meta("rank"));
    c.alpha = std::stof(meta("alpha"));
  } catch (const std::invalid_argument&) {
    throw Error(path.string() + ": metadata 'rank' or 'alpha' is not a number");
  }
  c.adapt_o_proj = meta("adapt_o_proj") == "true";
  LoraAdapters lora(model, c);
  for (const auto& info : lora.params_.tensors()) {
    f.expect_shape(info.name, info.shape);
    const auto values = f.read_f32(info.name);
    std::copy(values.begin(), values.end(), lora.params_.tensor(info.name).begin());
  }
  return lora;
}

}  // namespace uniwm::worldmodel
