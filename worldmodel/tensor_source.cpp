#include "worldmodel/tensor_source.h"

#include <cmath>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>

#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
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
  auto it = tensors_.find(name);
  if (it != tensors_.end()) {
    if (it->second.shape != shape)
      throw Error("random weights: tensor '" + name + "' asked for as " + shape_to_string(shape) + " and as " +
                  shape_to_string(it->second.shape));
    return it->second.values;
  }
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
  tensors_[name] = {shape, values};
  return values;
}

void RandomTensors::save_shards(const std::filesystem::path& dir, DType dtype, std::size_t shard_bytes) const {
  std::filesystem::create_directories(dir);
  std::vector<std::vector<std::string>> shards(1);
  std::size_t bytes = 0;
  for (const auto& [name, t] : tensors_) {
    const std::size_t size = t.values.size() * dtype_size(dtype);
    if (bytes > 0 && bytes + size > shard_bytes) {
      shards.emplace_back();
      bytes = 0;
    }
    shards.back().push_back(name);
    bytes += size;
  }
  auto write = [&](const std::vector<std::string>& names, const std::filesystem::path& path) {
    SafetensorsWriter w;
    w.set_metadata("format", "pt");
    for (const auto& n : names) w.add_f32(n, tensors_.at(n).shape, tensors_.at(n).values, dtype);
    w.write(path);
  };
  if (shards.size() == 1) {
    write(shards[0], dir / "model.safetensors");
    return;
  }
  nlohmann::json weight_map = nlohmann::json::object();
  std::size_t total = 0;
  for (std::size_t s = 0; s < shards.size(); ++s) {
    char file[64];
    std::snprintf(file, sizeof file, "model-%05zu-of-%05zu.safetensors", s + 1, shards.size());
    write(shards[s], dir / file);
    for (const auto& n : shards[s]) {
      weight_map[n] = file;
      total += tensors_.at(n).values.size() * dtype_size(dtype);
    }
  }
  write_json_file(dir / "model.safetensors.index.json", {{"metadata", {{"total_size", total}}}, {"weight_map", weight_map}});
}

}  // namespace uniwm::worldmodel
