#include "worldmodel/lora.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

LoraAdapters::LoraAdapters(const ModelConfig& model, LoraConfig config) : config_(config), layers_(model.num_hidden_layers) {
  if (config_.rank <= 0) throw Error("LoRA rank must be positive");
  targets_ = {"self_attn.q_proj", "self_attn.k_proj", "self_attn.v_proj"};
  if (config_.adapt_o_proj) targets_.push_back("self_attn.o_proj");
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

}  // namespace uniwm::worldmodel
