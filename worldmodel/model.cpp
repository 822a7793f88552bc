#include "worldmodel/model.h"

#include <cmath>
#include <algorithm>
#include <nlohmann/json.hpp>
#include <random>

#include "worldmodel/checkpoint.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/safetensors.h"

namespace uniwm::worldmodel {

namespace fs = std::filesystem;

std::string layer_tensor(int layer, const std::string& suffix) {
  return "model.layers." + std::to_string(layer) + "." + suffix;
}

void declare_model_tensors(const ModelConfig& c, ParameterSet& set) {
  const std::int64_t H = c.hidden_size, I = c.intermediate_size, V = c.vocab_size, KV = c.kv_dim();
  const std::int64_t heads = c.num_attention_heads, kv_heads = c.num_key_value_heads, d = c.head_dim();
  set.declare("model.embed_tokens.weight", {V, H});
  for (int l = 0; l < c.num_hidden_layers; ++l) {
    set.declare(layer_tensor(l, "input_layernorm.weight"), {H});
    set.declare(layer_tensor(l, "self_attn.q_proj.weight"), {H, H});
    set.declare(layer_tensor(l, "self_attn.k_proj.weight"), {KV, H});
    set.declare(layer_tensor(l, "self_attn.v_proj.weight"), {KV, H});
    set.declare(layer_tensor(l, "self_attn.o_proj.weight"), {H, H});
    set.declare(layer_tensor(l, "self_attn.q_norm.weight"), {heads, d});
    set.declare(layer_tensor(l, "self_attn.q_norm.bias"), {heads, d});
    set.declare(layer_tensor(l, "self_attn.k_norm.weight"), {kv_heads, d});
    set.declare(layer_tensor(l, "self_attn.k_norm.bias"), {kv_heads, d});
    set.declare(layer_tensor(l, "post_attention_layernorm.weight"), {H});
    set.declare(layer_tensor(l, "mlp.gate_proj.weight"), {I, H});
    set.declare(layer_tensor(l, "mlp.up_proj.weight"), {I, H});
    set.declare(layer_tensor(l, "mlp.down_proj.weight"), {H, I});
  }
  set.declare("model.norm.weight", {H});
  set.declare("lm_head.weight", {V, H});
}

Model::Model(ModelConfig config) : config_(std::move(config)) {
  config_.validate("model config");
  declare_model_tensors(config_, weights_);
  weights_.allocate();
}

Model Model::random(const ModelConfig& config, std::uint64_t seed, float std, float norm_jitter) {
  Model m(config);
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal(0.0f, std);
  std::normal_distribution<float> jitter(0.0f, 1.0f);
  for (const auto& t : m.weights_.tensors()) {
    auto values = m.weights_.tensor(t.name);
    const bool is_norm = t.name.find("norm") != std::string::npos;
    const bool is_bias = t.name.size() > 5 && t.name.compare(t.name.size() - 5, 5, ".bias") == 0;
    for (auto& v : values) {
      if (is_bias) v = norm_jitter * jitter(rng);
      else if (is_norm) v = 1.0f + norm_jitter * jitter(rng);
      else v = normal(rng);
    }
  }
  return m;
}

Model Model::load(const fs::path& dir) {
  Model m(ModelConfig::load(dir / "config.json"));
  const Checkpoint checkpoint(dir);
  for (const auto& t : m.weights_.tensors()) {
    const auto values = checkpoint.read_f32(t.name, t.shape);
    std::copy(values.begin(), values.end(), m.weights_.tensor(t.name).begin());
  }
  return m;
}

void Model::save(const fs::path& dir, DType dtype) const {
  fs::create_directories(dir);
  config_.save(dir / "config.json");
  SafetensorsWriter w;
  w.set_metadata("format", "pt");
  for (const auto& t : weights_.tensors()) w.add_f32(t.name, t.shape, weights_.tensor(t.name), dtype);
  w.write(dir / "model.safetensors");
}

}  // namespace uniwm::worldmodel
