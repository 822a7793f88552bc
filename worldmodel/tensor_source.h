#pragma once
// Where a network's weights come from when it is built: a checkpoint folder, or seeded random
// values (tests, benchmarks, `uniwm model init`). Both name tensors as Hugging Face does.
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "worldmodel/dtype.h"

namespace uniwm::worldmodel {

class TensorSource {
 public:
  virtual ~TensorSource() = default;
  // A floating tensor of exactly this shape as F32; throws naming the tensor (and file).
  virtual std::vector<float> read_f32(const std::string& name, const std::vector<std::int64_t>& shape) const = 0;
};

// Deterministic random weights, each tensor from its own name and the seed (so the order of
// reads does not matter): norm weights 1 + 0.1 n, biases 0.05 n, embeddings n, other weights
// n / sqrt(fan_in). Every tensor handed out is kept, so the set can be saved.
class RandomTensors final : public TensorSource {
 public:
  // keep = false: nothing is kept (streaming writers generate each tensor once).
  explicit RandomTensors(std::uint64_t seed, bool keep = true) : seed_(seed), keep_(keep) {}
  std::vector<float> read_f32(const std::string& name, const std::vector<std::int64_t>& shape) const override;

  struct Tensor {
    std::vector<std::int64_t> shape;
    std::vector<float> values;
  };
  const std::map<std::string, Tensor>& tensors() const { return tensors_; }
  // Writes the tensors as Hugging Face shards of about `shard_bytes` each with
  // model.safetensors.index.json (one model.safetensors when they fit in one shard).
  void save_shards(const std::filesystem::path& dir, DType dtype, std::size_t shard_bytes) const;

 private:
  std::uint64_t seed_;
  bool keep_;
  mutable std::map<std::string, Tensor> tensors_;
};

}  // namespace uniwm::worldmodel
