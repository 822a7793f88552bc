#pragma once
// LoRA adapters on the attention projections: W' = W + (alpha / r) B A with A [r, in]
// (random) and B [out, r] (zeros), so training starts from the base model exactly.
#include <cstdint>
#include <string>
#include <vector>

#include "worldmodel/model.h"

namespace uniwm::worldmodel {

struct LoraConfig {
  int rank = 8;
  float alpha = 16.0f;
  bool adapt_o_proj = false;
  std::uint64_t seed = 0;
  // The adapted projections ("self_attn.q_proj", ...); empty: q, k, v (and o when adapt_o_proj).
  std::vector<std::string> targets;
  bool rslora = false;  // PEFT's use_rslora: scale alpha / sqrt(r) instead of alpha / r
};

class LoraAdapters {
 public:
  LoraAdapters(const ModelConfig& model, LoraConfig config);

  const LoraConfig& config() const { return config_; }
  float scale() const;
  // Projections that carry an adapter, e.g. "self_attn.q_proj".
  const std::vector<std::string>& targets() const { return targets_; }
  bool adapts(int layer, const std::string& projection) const;
  static std::string a_name(int layer, const std::string& projection);  // "...q_proj.lora_A.weight"
  static std::string b_name(int layer, const std::string& projection);

  ParameterSet& params() { return params_; }
  const ParameterSet& params() const { return params_; }

  // Adds scale * B A into the base weights (for export and inference).
  void merge_into(Model& model) const;

  // adapter_model.safetensors with PEFT-style names and the config in the metadata.
  void save(const std::filesystem::path& path) const;
  static LoraAdapters load(const std::filesystem::path& path, const ModelConfig& model);

 private:
  LoraConfig config_;
  int layers_;
  std::vector<std::string> targets_;
  ParameterSet params_;
};

}  // namespace uniwm::worldmodel
