#include "worldmodel/safetensors.h"

#include <algorithm>
#include <cstring>
#include <nlohmann/json.hpp>
#include <sstream>

#include "worldmodel/atomic_write.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

using json = nlohmann::json;

std::int64_t checked_numel(const std::vector<std::int64_t>& shape, const std::string& where) {
  std::int64_t n = 1;
  for (std::int64_t d : shape) {
    if (d < 0) throw Error(where + ": negative dimension in shape " + shape_to_string(shape));
    if (d != 0 && n > (std::int64_t{1} << 50) / d) throw Error(where + ": shape " + shape_to_string(shape) + " too large");
    n *= d;
  }
  return n;
}

}  // namespace

std::string shape_to_string(const std::vector<std::int64_t>& shape) {
  std::string s = "[";
  for (std::size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}

std::int64_t TensorInfo::numel() const {
  std::int64_t n = 1;
  for (std::int64_t d : shape) n *= d;
  return n;
}

SafetensorsFile::SafetensorsFile(const std::filesystem::path& path, FileResidency residency) : file_(path, residency) {
  const std::string where = path.string();
  const auto bytes = file_.bytes();
  if (bytes.size() < 8) throw Error(where + ": truncated safetensors file (" + std::to_string(bytes.size()) + " bytes, no header length)");
  std::uint64_t header_len = 0;
  for (int i = 7; i >= 0; --i) header_len = (header_len << 8) | std::to_integer<std::uint64_t>(bytes[i]);
  if (header_len > kMaxHeaderBytes) throw Error(where + ": header length " + std::to_string(header_len) + " exceeds the 100 MiB limit");
  if (header_len < 2 || 8 + header_len > bytes.size()) {
    throw Error(where + ": header length " + std::to_string(header_len) + " does not fit in a file of " +
                std::to_string(bytes.size()) + " bytes (truncated?)");
  }
  const char* header_begin = reinterpret_cast<const char*>(bytes.data() + 8);
  if (header_begin[0] != '{') throw Error(where + ": header does not start with '{'");
  json header;
  try {
    header = json::parse(header_begin, header_begin + header_len);
  } catch (const json::parse_error& e) {
    throw Error(where + ": header is not valid JSON: " + e.what());
  }
  if (!header.is_object()) throw Error(where + ": header is not a JSON object");

  const std::size_t data_size = bytes.size() - 8 - header_len;
  const std::byte* data = bytes.data() + 8 + header_len;
  for (auto it = header.begin(); it != header.end(); ++it) {
    const std::string& name = it.key();
    const json& entry = it.value();
    if (name == "__metadata__") {
      if (!entry.is_object()) throw Error(where + ": __metadata__ is not an object");
      for (auto m = entry.begin(); m != entry.end(); ++m) {
        if (!m.value().is_string()) throw Error(where + ": __metadata__ value of '" + m.key() + "' is not a string");
        metadata_[m.key()] = m.value().get<std::string>();
      }
      continue;
    }
    const std::string tw = where + ": tensor '" + name + "'";
    if (!entry.is_object()) throw Error(tw + ": entry is not an object");
    if (!entry.contains("dtype") || !entry["dtype"].is_string()) throw Error(tw + ": missing dtype");
    if (!entry.contains("shape") || !entry["shape"].is_array()) throw Error(tw + ": missing shape");
    if (!entry.contains("data_offsets") || !entry["data_offsets"].is_array() || entry["data_offsets"].size() != 2)
      throw Error(tw + ": data_offsets must be [begin, end]");
    TensorInfo info;
    info.name = name;
    const auto dtype = parse_dtype(entry["dtype"].get<std::string>());
    if (!dtype) throw Error(tw + ": unsupported dtype " + entry["dtype"].get<std::string>());
    info.dtype = *dtype;
    for (const json& d : entry["shape"]) {
      if (!d.is_number_integer() || d.get<std::int64_t>() < 0) throw Error(tw + ": shape entries must be non-negative integers");
      info.shape.push_back(d.get<std::int64_t>());
    }
    const json& off = entry["data_offsets"];
    if (!off[0].is_number_unsigned() || !off[1].is_number_unsigned())
      throw Error(tw + ": data_offsets must be non-negative integers");
    const std::uint64_t begin = off[0].get<std::uint64_t>();
    const std::uint64_t end = off[1].get<std::uint64_t>();
    if (begin > end) throw Error(tw + ": data_offsets begin " + std::to_string(begin) + " > end " + std::to_string(end));
    if (end > data_size)
      throw Error(tw + ": data_offsets end " + std::to_string(end) + " beyond the data section of " +
                  std::to_string(data_size) + " bytes (truncated file?)");
    const std::int64_t numel = checked_numel(info.shape, tw);
    const std::uint64_t expected = static_cast<std::uint64_t>(numel) * dtype_size(info.dtype);
    if (end - begin != expected)
      throw Error(tw + ": holds " + std::to_string(end - begin) + " bytes but shape " + shape_to_string(info.shape) +
                  " of " + std::string(dtype_name(info.dtype)) + " needs " + std::to_string(expected));
    info.data = std::span<const std::byte>(data + begin, end - begin);
    tensors_.push_back(std::move(info));
  }
  std::sort(tensors_.begin(), tensors_.end(), [&](const TensorInfo& a, const TensorInfo& b) {
    return a.data.data() != b.data.data() ? a.data.data() < b.data.data() : a.data.size() < b.data.size();
  });
  for (std::size_t i = 1; i < tensors_.size(); ++i) {
    const auto& prev = tensors_[i - 1];
    const auto& cur = tensors_[i];
    if (prev.data.data() + prev.data.size() > cur.data.data() && !cur.data.empty())
      throw Error(where + ": tensors '" + prev.name + "' and '" + cur.name + "' overlap");
  }
  for (std::size_t i = 0; i < tensors_.size(); ++i) index_[tensors_[i].name] = i;
}

bool SafetensorsFile::contains(const std::string& name) const { return index_.count(name) != 0; }

const TensorInfo& SafetensorsFile::tensor(const std::string& name) const {
  auto it = index_.find(name);
  if (it == index_.end()) throw Error(path().string() + ": no tensor named '" + name + "'");
  return tensors_[it->second];
}

std::vector<float> SafetensorsFile::read_f32(const std::string& name) const {
  const TensorInfo& t = tensor(name);
  if (!is_floating(t.dtype))
    throw Error(path().string() + ": tensor '" + name + "' has dtype " + std::string(dtype_name(t.dtype)) +
                ", expected F32, F16 or BF16");
  std::vector<float> out(static_cast<std::size_t>(t.numel()));
  convert_to_f32(t.dtype, t.data, out);
  return out;
}

void SafetensorsFile::expect_shape(const std::string& name, const std::vector<std::int64_t>& shape) const {
  const TensorInfo& t = tensor(name);
  if (t.shape != shape)
    throw Error(path().string() + ": tensor '" + name + "' has shape " + shape_to_string(t.shape) + ", expected " +
                shape_to_string(shape));
}

void SafetensorsWriter::add(const std::string& name, DType dtype, std::vector<std::int64_t> shape,
                            std::span<const std::byte> data) {
  if (name.empty() || name == "__metadata__") throw Error("safetensors writer: invalid tensor name '" + name + "'");
  const std::int64_t numel = checked_numel(shape, "tensor '" + name + "'");
  if (static_cast<std::uint64_t>(numel) * dtype_size(dtype) != data.size())
    throw Error("safetensors writer: tensor '" + name + "' has " + std::to_string(data.size()) + " bytes, shape " +
                shape_to_string(shape) + " needs " + std::to_string(numel * dtype_size(dtype)));
  if (entries_.count(name)) throw Error("safetensors writer: duplicate tensor '" + name + "'");
  entries_[name] = Entry{dtype, std::move(shape), std::vector<std::byte>(data.begin(), data.end())};
}

void SafetensorsWriter::add_f32(const std::string& name, std::vector<std::int64_t> shape,
                                std::span<const float> values, DType stored_as) {
  const auto raw = convert_from_f32(stored_as, values);
  add(name, stored_as, std::move(shape), raw);
}

void SafetensorsWriter::add_i32(const std::string& name, std::vector<std::int64_t> shape,
                                std::span<const std::int32_t> values) {
  add(name, DType::I32, std::move(shape), std::as_bytes(values));
}

void SafetensorsWriter::add_i64(const std::string& name, std::vector<std::int64_t> shape,
                                std::span<const std::int64_t> values) {
  add(name, DType::I64, std::move(shape), std::as_bytes(values));
}

void SafetensorsWriter::add_u8(const std::string& name, std::vector<std::int64_t> shape,
                               std::span<const std::uint8_t> values) {
  add(name, DType::U8, std::move(shape), std::as_bytes(values));
}

void SafetensorsWriter::write(const std::filesystem::path& path) const {
  json header = json::object();
  if (!metadata_.empty()) header["__metadata__"] = metadata_;
  std::uint64_t offset = 0;
  for (const auto& [name, e] : entries_) {
    header[name] = {{"dtype", std::string(dtype_name(e.dtype))},
                    {"shape", e.shape},
                    {"data_offsets", {offset, offset + e.data.size()}}};
    offset += e.data.size();
  }
  std::string text = header.dump();
  // Pad with spaces so the data section starts 8-byte aligned, as Hugging Face does.
  while ((text.size() % 8) != 0) text.push_back(' ');
  write_file_atomically(path, [&](std::ostream& out) {
    std::uint64_t n = text.size();
    unsigned char len[8];
    for (int i = 0; i < 8; ++i) len[i] = static_cast<unsigned char>((n >> (8 * i)) & 0xff);
    out.write(reinterpret_cast<const char*>(len), 8);
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    for (const auto& [name, e] : entries_)
      out.write(reinterpret_cast<const char*>(e.data.data()), static_cast<std::streamsize>(e.data.size()));
  });
}

}  // namespace uniwm::worldmodel
