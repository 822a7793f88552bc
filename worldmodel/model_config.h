#pragma once
// Hyper-parameters of the Chameleon-architecture language model, read from and written to a
// Hugging Face style config.json.
#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <string>

namespace uniwm::worldmodel {

struct ModelConfig {
  int vocab_size = 4096;
  int hidden_size = 256;
  int intermediate_size = 688;
  int num_hidden_layers = 6;
  int num_attention_heads = 8;
  int num_key_value_heads = 8;
  int max_position_embeddings = 2048;
  double rope_theta = 10000.0;
  double rms_norm_eps = 1e-5;
  bool swin_norm = false;

  int head_dim() const { return hidden_size / num_attention_heads; }
  int kv_dim() const { return num_key_value_heads * head_dim(); }

  void validate(const std::string& where) const;
  nlohmann::json to_json() const;
  static ModelConfig from_json(const nlohmann::json& j, const std::string& where);
  static ModelConfig load(const std::filesystem::path& path);
  void save(const std::filesystem::path& path) const;
};

}  // namespace uniwm::worldmodel
