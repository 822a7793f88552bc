#pragma once
// The Chameleon-architecture language model's weights, under their Hugging Face tensor names,
// in one contiguous float buffer; loading and saving a model folder (config.json,
// model.safetensors or a sharded index, the vocabulary JSON beside them).
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <span>
#include <string>

#include "worldmodel/dtype.h"
#include "worldmodel/model_config.h"
#include "worldmodel/parameters.h"
#include "worldmodel/weight_matrix.h"

namespace uniwm::worldmodel {

std::string layer_tensor(int layer, const std::string& suffix);  // "model.layers.3.<suffix>"

class Checkpoint;

// How a loaded model holds its weights. Owned: every tensor widened to F32 in one buffer
// (trainable). Mapped: the projection, embedding and lm_head matrices stay in the
// memory-mapped checkpoint in their stored dtype (read-only; a BF16 7B model takes 14 GB, not
// 28), the small norm tensors are widened. Resident: as Mapped, from a private copy of the files
// in huge pages (FileResidency::HugePages): the fastest decode; that memory is neither shared
// nor evictable.
enum class WeightStorage { Owned, Mapped, Resident };

class Model {
 public:
  explicit Model(ModelConfig config);  // zero weights with the full layout

  // Deterministic random weights for a seed: matrices normal(0, std); norm weights
  // 1 + jitter * normal and biases jitter * normal (jitter 0: ones and zeros).
  static Model random(const ModelConfig& config, std::uint64_t seed, float std = 0.02f, float norm_jitter = 0.0f);
  // Loads config.json and the weights (F32, F16 or BF16; one file or shards) from a model
  // folder. Every tensor's presence, shape, dtype and finiteness is checked before returning.
  static Model load(const std::filesystem::path& dir, WeightStorage storage = WeightStorage::Owned);
  // Writes config.json and model.safetensors (F32, or F16/BF16 when asked), or shards of about
  // shard_bytes with an index when shard_bytes > 0 and the weights exceed it. Owned models only.
  void save(const std::filesystem::path& dir, DType dtype = DType::F32, std::size_t shard_bytes = 0) const;

  const ModelConfig& config() const { return config_; }
  WeightStorage storage() const { return storage_; }
  // Every weight as F32, for training and saving; throws for a mapped model.
  ParameterSet& weights();
  const ParameterSet& weights() const;
  // Replaces whole matrices by views that `owner` keeps alive (PEFT's modules_to_save, a
  // resized embedding). The embedding and lm_head may change the vocabulary size, together;
  // every other matrix keeps its shape. An owned model copies the values in (and is rebuilt
  // with the new vocabulary size); a mapped one reads the views where they lie.
  void replace_matrices(const std::map<std::string, WeightMatrix>& views, std::shared_ptr<const void> owner,
                        const std::string& where);
  // The precision of every matrix's products from now on (see MatmulPrecision): mapped ones,
  // and owned F32 ones (mixed-precision training: the weights stay F32, the products run in BF16).
  void set_matmul_precision(MatmulPrecision precision);
  MatmulPrecision matmul_precision() const { return precision_; }
  // What the forward reads: a matrix in its stored dtype, a vector as F32.
  WeightMatrix matrix(const std::string& name) const;
  std::span<const float> tensor(const std::string& name) const;

 private:
  struct MappedTag {};
  Model(ModelConfig config, MappedTag) : config_(std::move(config)) {}
  std::string checkpoint_dir() const;

  ModelConfig config_;
  ParameterSet weights_;  // Owned: every tensor; Mapped: the ones not in mapped_
  std::shared_ptr<const Checkpoint> checkpoint_;
  std::map<std::string, WeightMatrix> mapped_;
  std::vector<std::shared_ptr<const void>> owners_;  // files that replaced matrices live in
  MatmulPrecision precision_ = MatmulPrecision::F32;
  WeightStorage storage_ = WeightStorage::Owned;
};

// True for the tensors a mapped model keeps in the checkpoint (the large matrices).
bool is_mapped_matrix(const std::string& name);

// Declares every tensor of a config under its Hugging Face name.
void declare_model_tensors(const ModelConfig& config, ParameterSet& set);

}  // namespace uniwm::worldmodel
