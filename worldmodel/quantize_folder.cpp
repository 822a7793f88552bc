#include "worldmodel/quantize_folder.h"

#include <algorithm>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "worldmodel/checkpoint.h"
#include "worldmodel/error.h"
#include "worldmodel/int8_quantization.h"
#include "worldmodel/json_file.h"
#include "worldmodel/model.h"

namespace uniwm::worldmodel {

namespace fs = std::filesystem;

namespace {

bool quantised_to_int8(const std::string& name, const TensorInfo& t) { return is_mapped_matrix(name) && t.shape.size() == 2; }

// The input's tensors, with each int8 matrix quantised once (its values and then its scales are
// asked for one after the other: names sort "X.weight" right before "X.weight_scale").
class QuantisingSource final : public TensorSource {
 public:
  explicit QuantisingSource(const Checkpoint& in) : in_(in) {}
  void quantise(const std::string& matrix) { scale_of_[int8_scale_name(matrix)] = matrix, matrices_.insert(matrix); }
  std::vector<float> read_f32(const std::string& name, const std::vector<std::int64_t>& shape) const override {
    if (auto it = scale_of_.find(name); it != scale_of_.end()) return quantised(it->second).scales;
    if (matrices_.count(name)) return quantised(name).values;
    return in_.read_f32(name, shape);
  }

 private:
  const Int8Rows& quantised(const std::string& matrix) const {
    if (last_ != matrix) {
      const auto& shape = in_.tensor(matrix).shape;
      last_q_ = quantize_int8_rows(in_.read_f32(matrix, shape), shape[0], shape[1]);
      last_ = matrix;
    }
    return last_q_;
  }
  const Checkpoint& in_;
  std::map<std::string, std::string> scale_of_;
  std::set<std::string> matrices_;
  mutable std::string last_;
  mutable Int8Rows last_q_;
};

}  // namespace

void quantize_folder(const fs::path& in, const fs::path& out, DType dtype, std::size_t shard_bytes) {
  if (dtype != DType::BF16 && dtype != DType::I8) throw Error("quantize: dtype " + std::string(dtype_name(dtype)) + " is neither BF16 nor I8");
  if (!fs::exists(in / "config.json")) throw Error(in.string() + ": not a model folder (no config.json)");
  if (fs::exists(out) && fs::equivalent(in, out)) throw Error("quantize: --out is the input folder " + in.string());
  const Checkpoint ckpt(in);  // every shard and tensor checked before anything is written
  std::set<fs::path> weight_files = {"model.safetensors", "model.safetensors.index.json"};
  for (const auto& name : ckpt.names()) weight_files.insert(ckpt.file_of(name).path().filename());

  std::vector<TensorToWrite> tensors;
  QuantisingSource source(ckpt);
  for (const auto& name : ckpt.names()) {
    const TensorInfo& t = ckpt.tensor(name);
    if (name.size() > 6 && name.compare(name.size() - 6, 6, "_scale") == 0 && ckpt.contains(name.substr(0, name.size() - 6)) &&
        ckpt.tensor(name.substr(0, name.size() - 6)).dtype == DType::I8)
      continue;  // the scales of an int8 input matrix: written again with it
    if (!is_floating(t.dtype) && t.dtype != DType::I8)
      throw Error(ckpt.file_of(name).path().string() + ": tensor '" + name + "' has dtype " + std::string(dtype_name(t.dtype)) +
                  ", which quantize does not convert");
    if (dtype == DType::I8 && quantised_to_int8(name, t)) {
      source.quantise(name);
      tensors.push_back({name, t.shape, DType::I8});
      tensors.push_back({int8_scale_name(name), {t.shape[0]}, DType::F32});
    } else {
      tensors.push_back({name, t.shape, dtype == DType::BF16 || t.dtype == DType::I8 ? DType::BF16 : t.dtype});
    }
  }
  std::sort(tensors.begin(), tensors.end(), [](const TensorToWrite& a, const TensorToWrite& b) { return a.name < b.name; });

  fs::create_directories(out);
  for (const auto& entry : fs::directory_iterator(in))
    if (entry.is_regular_file() && !weight_files.count(entry.path().filename()))
      fs::copy_file(entry.path(), out / entry.path().filename(), fs::copy_options::overwrite_existing);
  const std::size_t shards = shard_bytes > 0 ? shard_bytes : ckpt.sharded() ? std::size_t{5} << 30 : 0;
  write_checkpoint(out, tensors, source, DType::F32, shards, ckpt.sharded());
  nlohmann::json config = read_json_file(in / "config.json", "config");
  config.erase("quantization_config");
  if (dtype == DType::I8)
    config["quantization_config"] = {{"quant_method", "uniwm_int8_weight_only"}, {"bits", 8}, {"symmetric", true},
                                     {"granularity", "per output row"}, {"scale_suffix", "_scale"}};
  else
    config["torch_dtype"] = "bfloat16";
  write_json_file(out / "config.json", config);
}

}  // namespace uniwm::worldmodel
