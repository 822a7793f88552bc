#pragma once
// Hugging Face safetensors: u64 LE header length, a JSON header mapping tensor names to
// {dtype, shape, data_offsets} (plus optional "__metadata__" of string pairs), raw data.
// No packaged C++ library reads this format, so the reader and writer are written here.
#include <cstdint>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <vector>

#include "worldmodel/dtype.h"
#include "worldmodel/mapped_file.h"

namespace uniwm::worldmodel {

struct TensorInfo {
  std::string name;
  DType dtype = DType::F32;
  std::vector<std::int64_t> shape;
  std::span<const std::byte> data;  // inside the mapping, valid while the file is open
  std::int64_t numel() const;
};

// A validated, memory-mapped safetensors file. Move-only.
class SafetensorsFile {
 public:
  static constexpr std::uint64_t kMaxHeaderBytes = 100u << 20;  // same bound as Hugging Face

  explicit SafetensorsFile(const std::filesystem::path& path, FileResidency residency = FileResidency::PageCache);

  const std::filesystem::path& path() const { return file_.path(); }
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  const std::vector<TensorInfo>& tensors() const { return tensors_; }  // sorted by offset
  bool contains(const std::string& name) const;
  const TensorInfo& tensor(const std::string& name) const;  // throws naming file and tensor

  // Values of a floating tensor as F32 (F16 and BF16 converted).
  std::vector<float> read_f32(const std::string& name) const;
  // Checks the shape of a tensor, naming the file and tensor on mismatch.
  void expect_shape(const std::string& name, const std::vector<std::int64_t>& shape) const;

 private:
  MappedFile file_;
  std::map<std::string, std::string> metadata_;
  std::vector<TensorInfo> tensors_;
  std::map<std::string, std::size_t> index_;
};

// Collects tensors and writes them as one safetensors file (atomically).
class SafetensorsWriter {
 public:
  void add(const std::string& name, DType dtype, std::vector<std::int64_t> shape,
           std::span<const std::byte> data);
  void add_f32(const std::string& name, std::vector<std::int64_t> shape, std::span<const float> values,
               DType stored_as = DType::F32);
  void add_i32(const std::string& name, std::vector<std::int64_t> shape, std::span<const std::int32_t> values);
  void add_i64(const std::string& name, std::vector<std::int64_t> shape, std::span<const std::int64_t> values);
  void add_u8(const std::string& name, std::vector<std::int64_t> shape, std::span<const std::uint8_t> values);
  void set_metadata(const std::string& key, const std::string& value) { metadata_[key] = value; }
  void write(const std::filesystem::path& path) const;

 private:
  struct Entry {
    DType dtype;
    std::vector<std::int64_t> shape;
    std::vector<std::byte> data;
  };
  std::map<std::string, Entry> entries_;  // written in name order: deterministic files
  std::map<std::string, std::string> metadata_;
};

std::string shape_to_string(const std::vector<std::int64_t>& shape);

}  // namespace uniwm::worldmodel
