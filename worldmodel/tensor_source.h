#pragma once
// Where a network's weights come from when it is built or written: a checkpoint folder, or
// seeded random values (tests, benchmarks, `uniwm model init`). Both name tensors as Hugging
// Face does.
#include <cstdint>
#include <string>
#include <vector>


namespace uniwm::worldmodel {

class TensorSource {
 public:
  virtual ~TensorSource() = default;
  // A floating tensor of exactly this shape as F32; throws naming the tensor (and file).
  virtual std::vector<float> read_f32(const std::string& name, const std::vector<std::int64_t>& shape) const = 0;
};

// Deterministic random weights, each tensor from its own name and the seed (so the order of
// reads does not matter): norm weights 1 + 0.1 n, biases 0.05 n, embeddings n, other weights
// n / sqrt(fan_in). Nothing is kept: each read generates the tensor afresh.
class RandomTensors final : public TensorSource {
 public:
  explicit RandomTensors(std::uint64_t seed) : seed_(seed) {}
  std::vector<float> read_f32(const std::string& name, const std::vector<std::int64_t>& shape) const override;

 private:
  std::uint64_t seed_;
};

}  // namespace uniwm::worldmodel
