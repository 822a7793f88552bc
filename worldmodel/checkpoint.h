#pragma once
// The weights of a model folder as Hugging Face writes them: one model.safetensors, or shards
// named by model.safetensors.index.json. Every shard is opened (memory-mapped) and every name
// the index gives is checked against its shard up front, so a missing shard or tensor is
// reported before any long work, naming the file and the tensor.
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "worldmodel/safetensors.h"
#include "worldmodel/tensor_source.h"

namespace uniwm::worldmodel {

// One tensor to write, by name and shape; its values come from a TensorSource.
struct TensorToWrite {
  std::string name;
  std::vector<std::int64_t> shape;
  std::optional<DType> dtype = std::nullopt;  // stored as this instead of the checkpoint's dtype (a quantised matrix, its scales)
};

// Writes tensors as Hugging Face does: one model.safetensors, or (when they exceed
// shard_bytes > 0, or always_index) shards model-0000K-of-0000N.safetensors of about
// shard_bytes each and model.safetensors.index.json. Values are read from `values` one shard
// at a time, so memory stays at about a shard. Each file is written atomically.
void write_checkpoint(const std::filesystem::path& dir, const std::vector<TensorToWrite>& tensors, const TensorSource& values,
                      DType dtype, std::size_t shard_bytes = 0, bool always_index = false);

class Checkpoint final : public TensorSource {
 public:
  // residency: where the files' bytes lie (mapped_file.h).
  explicit Checkpoint(const std::filesystem::path& dir, FileResidency residency = FileResidency::PageCache);

  const std::filesystem::path& dir() const { return dir_; }
  bool sharded() const { return sharded_; }
  bool contains(const std::string& name) const { return where_.count(name) != 0; }
  // Every tensor name, sorted.
  std::vector<std::string> names() const;
  // The file that holds a tensor; throws naming the folder and the tensor when it is absent.
  const SafetensorsFile& file_of(const std::string& name) const;
  const TensorInfo& tensor(const std::string& name) const { return file_of(name).tensor(name); }
  // A tensor of the given shape as F32 (BF16/F16 widened, an int8 matrix times its row scales),
  // checked finite; errors name the file and the tensor.
  std::vector<float> read_f32(const std::string& name, const std::vector<std::int64_t>& shape) const override;
  // The row scales of an int8 matrix of `rows` rows (int8_quantization.h), checked: present,
  // [rows], floating, finite and positive; errors name the file and both tensors.
  std::vector<float> int8_row_scales(const std::string& weight_name, std::int64_t rows) const;
  // Throws naming the file and tensor unless the tensor has this shape.
  void expect_shape(const std::string& name, const std::vector<std::int64_t>& shape) const;

 private:
  std::filesystem::path dir_;
  bool sharded_ = false;
  std::vector<std::unique_ptr<SafetensorsFile>> files_;
  std::map<std::string, const SafetensorsFile*> where_;
};

}  // namespace uniwm::worldmodel
