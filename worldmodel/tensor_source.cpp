#include "worldmodel/tensor_source.h"

#include <cmath>
#include <functional>
#include <random>

#include "worldmodel/error.h"
#include "worldmodel/safetensors.h"

namespace uniwm::worldmodel {

namespace {

bool ends_with(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

// FNV-1a: a name's seed that is the same on every platform (std::hash is not).
std::uint64_t name_hash(const std::string& name) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : name) h = (h ^ c) * 1099511628211ull;
  return h;
}

}  // namespace

std::vector<float> RandomTensors::read_f32(const std::string& name, const std::vector<std::int64_t>& shape) const {
  std::int64_t numel = 1, fan_in = 1;
  for (std::size_t i = 0; i < shape.size(); ++i) {
    numel *= shape[i];
    if (i > 0) fan_in *= shape[i];
  }
  std::mt19937_64 rng(seed_ ^ name_hash(name));
  std::normal_distribution<float> normal(0.0f, 1.0f);
  std::vector<float> values(numel);
  const bool is_norm = name.find("norm") != std::string::npos && ends_with(name, ".weight");
  const bool is_bias = ends_with(name, ".bias");
  const bool is_embedding = name.find("embed") != std::string::npos;
  const float scale = 1.0f / std::sqrt(static_cast<float>(fan_in));
  for (auto& v : values) {
    const float n = normal(rng);
    v = is_norm ? 1.0f + 0.1f * n : is_bias ? 0.05f * n : is_embedding ? n : n * scale;
  }
  return values;
}

}  // namespace uniwm::worldmodel
