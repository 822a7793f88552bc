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
  // Hugging Face computes RoPE for any position and its generate() only warns past
  // max_position_embeddings; a Chameleon folder (config.json with vq_config) follows it, so an
  // official prompt plus its 804 new tokens may pass Anole's 4096. Models trained here keep the
  // limit they were trained within as a hard one.
  bool positions_past_maximum = false;

  int head_dim() const { return hidden_size / num_attention_heads; }
  int kv_dim() const { return num_key_value_heads * head_dim(); }

  void validate(const std::string& where) const;
  // Refuses `positions` past max_position_embeddings (the error starts with `what`), or warns
  // once per process where positions_past_maximum allows them.
  void check_positions(int positions, const std::string& what) const;
  nlohmann::json to_json() const;
  static ModelConfig from_json(const nlohmann::json& j, const std::string& where);
  static ModelConfig load(const std::filesystem::path& path);
  void save(const std::filesystem::path& path) const;
};

}  // namespace uniwm::worldmodel
