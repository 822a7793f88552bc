#include "worldmodel/checkpoint.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "worldmodel/error.h"
#include "worldmodel/int8_quantization.h"
#include "worldmodel/json_file.h"

namespace uniwm::worldmodel {

namespace fs = std::filesystem;

namespace {

// Shard file name -> the tensor names the index puts in it.
std::map<std::string, std::vector<std::string>> read_index(const fs::path& index) {
  const nlohmann::json j = read_json_file(index, "checkpoint index");
  if (!j.is_object() || !j.contains("weight_map") || !j.at("weight_map").is_object())
    throw Error(index.string() + ": field 'weight_map' is missing or not an object");
  std::map<std::string, std::vector<std::string>> shards;
  for (auto it = j.at("weight_map").begin(); it != j.at("weight_map").end(); ++it) {
    if (!it.value().is_string())
      throw Error(index.string() + ": weight_map entry '" + it.key() + "' is not a file name");
    const std::string shard = it.value().get<std::string>();
    if (shard.empty() || fs::path(shard).has_parent_path() || shard == "..")
      throw Error(index.string() + ": weight_map entry '" + it.key() + "' names '" + shard +
                  "', not a file in the folder");
    shards[shard].push_back(it.key());
  }
  if (shards.empty()) throw Error(index.string() + ": weight_map is empty");
  return shards;
}

}  // namespace

void write_checkpoint(const fs::path& dir, const std::vector<TensorToWrite>& tensors, const TensorSource& values, DType dtype,
                      std::size_t shard_bytes, bool always_index) {
  fs::create_directories(dir);
  std::vector<std::vector<const TensorToWrite*>> shards(1);
  std::size_t bytes = 0;
  for (const auto& t : tensors) {
    std::size_t size = dtype_size(t.dtype.value_or(dtype));
    for (auto d : t.shape) size *= static_cast<std::size_t>(d);
    if (shard_bytes > 0 && bytes > 0 && bytes + size > shard_bytes) {
      shards.emplace_back();
      bytes = 0;
    }
    shards.back().push_back(&t);
    bytes += size;
  }
  nlohmann::json weight_map = nlohmann::json::object();
  std::size_t total = 0;
  auto write = [&](const std::vector<const TensorToWrite*>& part, const std::string& file) {
    SafetensorsWriter w;
    w.set_metadata("format", "pt");
    for (const auto* t : part) {
      const auto v = values.read_f32(t->name, t->shape);
      const DType stored = t->dtype.value_or(dtype);
      w.add_f32(t->name, t->shape, v, stored);
      weight_map[t->name] = file;
      total += v.size() * dtype_size(stored);
    }
    w.write(dir / file);
  };
  if (shards.size() == 1 && !always_index) {
    write(shards[0], "model.safetensors");
    return;
  }
  for (std::size_t s = 0; s < shards.size(); ++s) {
    char file[64];
    std::snprintf(file, sizeof file, "model-%05zu-of-%05zu.safetensors", s + 1, shards.size());
    write(shards[s], file);
  }
  write_json_file(dir / "model.safetensors.index.json", {{"metadata", {{"total_size", total}}}, {"weight_map", weight_map}});
}

Checkpoint::Checkpoint(const fs::path& dir, FileResidency residency) : dir_(dir) {
  const fs::path index = dir / "model.safetensors.index.json";
  const fs::path single = dir / "model.safetensors";
  if (fs::exists(index)) {
    sharded_ = true;
    const auto shards = read_index(index);
    for (const auto& [shard, names] : shards) {
      const fs::path path = dir / shard;
      if (!fs::exists(path))
        throw Error(path.string() + ": shard missing (model.safetensors.index.json puts '" + names.front() + "' in it)");
      files_.push_back(std::make_unique<SafetensorsFile>(path, residency));
      for (const auto& name : names) {
        if (!files_.back()->contains(name))
          throw Error(path.string() + ": tensor '" + name + "' is absent, but model.safetensors.index.json puts it here");
        where_[name] = files_.back().get();
      }
    }
  } else if (fs::exists(single)) {
    files_.push_back(std::make_unique<SafetensorsFile>(single, residency));
    for (const auto& t : files_.back()->tensors()) where_[t.name] = files_.back().get();
  } else {
    throw Error(dir.string() + ": no model.safetensors or model.safetensors.index.json");
  }
}

std::vector<std::string> Checkpoint::names() const {
  std::vector<std::string> out;
  out.reserve(where_.size());
  for (const auto& [name, file] : where_) out.push_back(name);
  return out;
}

const SafetensorsFile& Checkpoint::file_of(const std::string& name) const {
  auto it = where_.find(name);
  if (it == where_.end())
    throw Error(dir_.string() + ": tensor '" + name + "' is missing" + (sharded_ ? " from the index" : ""));
  return *it->second;
}

void Checkpoint::expect_shape(const std::string& name, const std::vector<std::int64_t>& shape) const {
  file_of(name).expect_shape(name, shape);
}

std::vector<float> Checkpoint::int8_row_scales(const std::string& weight_name, std::int64_t rows) const {
  const std::string name = int8_scale_name(weight_name);
  const SafetensorsFile& weights = file_of(weight_name);
  if (!contains(name))
    throw Error(weights.path().string() + ": int8 tensor '" + weight_name + "' has no scales '" + name + "' (uniwm model quantize writes both)");
  const SafetensorsFile& file = file_of(name);
  const TensorInfo& t = file.tensor(name);
  if (t.shape != std::vector<std::int64_t>{rows})
    throw Error(file.path().string() + ": scales '" + name + "' do not match the " + std::to_string(rows) + " rows of '" + weight_name + "'");
  if (!is_floating(t.dtype)) throw Error(file.path().string() + ": scales '" + name + "' have dtype " + std::string(dtype_name(t.dtype)));
  std::vector<float> scales = file.read_f32(name);
  for (std::size_t r = 0; r < scales.size(); ++r)
    if (!(std::isfinite(scales[r]) && scales[r] > 0.0f))
      throw Error(file.path().string() + ": scales '" + name + "' hold " + std::to_string(scales[r]) + " at row " + std::to_string(r) +
                  ", not a positive finite scale");
  return scales;
}

std::vector<float> Checkpoint::read_f32(const std::string& name, const std::vector<std::int64_t>& shape) const {
  const SafetensorsFile& file = file_of(name);
  file.expect_shape(name, shape);
  if (file.tensor(name).dtype == DType::I8 && shape.size() == 2) {
    const std::vector<float> scales = int8_row_scales(name, shape[0]);
    const TensorInfo& t = file.tensor(name);
    std::vector<float> values(t.data.size());
    convert_to_f32(DType::I8, t.data, values);
    for (std::size_t i = 0; i < values.size(); ++i) values[i] *= scales[i / static_cast<std::size_t>(shape[1])];
    return values;
  }
  if (!is_floating(file.tensor(name).dtype))
    throw Error(file.path().string() + ": tensor '" + name + "' has dtype " +
                std::string(dtype_name(file.tensor(name).dtype)) + ", a floating type is needed");
  std::vector<float> values = file.read_f32(name);
  for (std::size_t i = 0; i < values.size(); ++i)
    if (!std::isfinite(values[i]))
      throw Error(file.path().string() + ": tensor '" + name + "' holds a non-finite value at element " + std::to_string(i));
  return values;
}

}  // namespace uniwm::worldmodel
