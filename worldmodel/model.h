#pragma once
// The Chameleon-architecture language model's weights, under their Hugging Face tensor names,
// in one contiguous float buffer; loading and saving a model folder (config.json,
// model.safetensors or a sharded index, the vocabulary JSON beside them).
#include <cstdint>
#include <filesystem>
#include <string>

#include "worldmodel/dtype.h"
#include "worldmodel/model_config.h"
#include "worldmodel/parameters.h"

namespace uniwm::worldmodel {

std::string layer_tensor(int layer, const std::string& suffix);  // "model.layers.3.<suffix>"

class Model {
 public:
  explicit Model(ModelConfig config);  // zero weights with the full layout

  // Deterministic random weights for a seed: matrices normal(0, std); norm weights
  // 1 + jitter * normal and biases jitter * normal (jitter 0: ones and zeros).
  static Model random(const ModelConfig& config, std::uint64_t seed, float std = 0.02f, float norm_jitter = 0.0f);
  // Loads config.json and the weights (F32, F16 or BF16) from a model folder.
  static Model load(const std::filesystem::path& dir);
  // Writes config.json and model.safetensors (F32, or F16/BF16 when asked).
  void save(const std::filesystem::path& dir, DType dtype = DType::F32) const;

  const ModelConfig& config() const { return config_; }
  ParameterSet& weights() { return weights_; }
  const ParameterSet& weights() const { return weights_; }

 private:
  ModelConfig config_;
  ParameterSet weights_;
};

// Declares every tensor of a config under its Hugging Face name.
void declare_model_tensors(const ModelConfig& config, ParameterSet& set);

}  // namespace uniwm::worldmodel
