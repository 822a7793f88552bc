#include "worldmodel/average_folder.h"

#include <cmath>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>

#include "worldmodel/checkpoint.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"

namespace uniwm::worldmodel {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The files that give token ids their meaning: averaging rows of folders that disagree here
// would mix different tokens.
const char* const kIdentityFiles[] = {"tokenizer.json", "uniwm_vocabulary.json", "image_tokenizer.safetensors"};
// Training state: meaningless for an average, and its presence would let `uniwm train` resume it.
const std::set<std::string> kTrainingFiles = {"optimizer.safetensors", "optimizer_image_pixel_map.safetensors",
                                             "image_pixel_map.safetensors", "trainer_state.json", "train.log",
                                             "train_config.json", "averaged_from.json"};

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw Error(p.string() + ": cannot be read");
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::string shape_text(const std::vector<std::int64_t>& shape) {
  std::ostringstream s;
  s << "[";
  for (std::size_t i = 0; i < shape.size(); ++i) s << (i ? ", " : "") << shape[i];
  return s.str() + "]";
}

json architecture(const fs::path& dir) {
  if (!fs::exists(dir / "config.json")) throw Error(dir.string() + ": not a model folder (no config.json)");
  json c = read_json_file(dir / "config.json", "config");
  c.erase("torch_dtype");  // a BF16 copy of a folder is still the same architecture
  return c;
}

std::vector<double> normalised(std::vector<double> weights, std::size_t inputs) {
  if (weights.empty()) weights.assign(inputs, 1.0);
  if (weights.size() != inputs)
    throw Error("average: " + std::to_string(weights.size()) + " weights for " + std::to_string(inputs) + " model folders");
  double sum = 0;
  for (std::size_t i = 0; i < weights.size(); ++i) {
    if (!std::isfinite(weights[i]) || weights[i] <= 0) throw Error("average: weight " + std::to_string(i + 1) + " is not a positive number");
    sum += weights[i];
  }
  for (double& w : weights) w /= sum;
  return weights;
}

// Every input agrees with the first: architecture, the id-defining files, tensor names,
// shapes and (floating) dtypes. Errors name the folder and the file, field or tensor.
void check_compatible(const std::vector<std::unique_ptr<Checkpoint>>& ckpts) {
  const fs::path& first = ckpts.front()->dir();
  const json arch = architecture(first);
  const auto names = ckpts.front()->names();
  for (const auto& name : names) {
    const DType d = ckpts.front()->tensor(name).dtype;
    if (!is_floating(d))
      throw Error(ckpts.front()->file_of(name).path().string() + ": tensor '" + name + "' has dtype " + std::string(dtype_name(d)) +
                  "; average floating weights (quantise after averaging)");
  }
  for (std::size_t i = 1; i < ckpts.size(); ++i) {
    const Checkpoint& other = *ckpts[i];
    const json a = architecture(other.dir());
    for (const auto& [key, value] : arch.items())
      if (!a.contains(key) || a[key] != value)
        throw Error(other.dir().string() + "/config.json: '" + key + "' is " + (a.contains(key) ? a[key].dump() : "absent") +
                    ", " + first.string() + " has " + value.dump());
    for (const auto& [key, value] : a.items())
      if (!arch.contains(key)) throw Error(other.dir().string() + "/config.json: '" + key + "' is not in " + first.string() + "/config.json");
    for (const char* f : kIdentityFiles) {
      if (!fs::exists(first / f)) continue;
      if (!fs::exists(other.dir() / f)) throw Error(other.dir().string() + ": no " + f + ", which " + first.string() + " has");
      if (file_bytes(first / f) != file_bytes(other.dir() / f))
        throw Error(other.dir().string() + "/" + f + " differs from " + first.string() + "/" + f + ": the token ids mean different things");
    }
    const auto other_names = other.names();
    for (const auto& name : other_names)
      if (!ckpts.front()->contains(name)) throw Error(other.dir().string() + ": tensor '" + name + "' is not in " + first.string());
    for (const auto& name : names) {
      if (!other.contains(name)) throw Error(other.dir().string() + ": no tensor '" + name + "', which " + first.string() + " has");
      const auto& want = ckpts.front()->tensor(name).shape;
      const TensorInfo& got = other.tensor(name);
      if (got.shape != want)
        throw Error(other.file_of(name).path().string() + ": tensor '" + name + "' has shape " + shape_text(got.shape) + ", " +
                    first.string() + " has " + shape_text(want));
      if (!is_floating(got.dtype))
        throw Error(other.file_of(name).path().string() + ": tensor '" + name + "' has dtype " + std::string(dtype_name(got.dtype)) +
                    "; average floating weights (quantise after averaging)");
    }
  }
}

// The weighted mean of one tensor over the inputs, summed in double.
class AveragingSource final : public TensorSource {
 public:
  AveragingSource(const std::vector<std::unique_ptr<Checkpoint>>& ckpts, const std::vector<double>& weights)
      : ckpts_(ckpts), weights_(weights) {}
  std::vector<float> read_f32(const std::string& name, const std::vector<std::int64_t>& shape) const override {
    std::vector<double> sum;
    for (std::size_t i = 0; i < ckpts_.size(); ++i) {
      const std::vector<float> v = ckpts_[i]->read_f32(name, shape);
      if (sum.empty()) sum.assign(v.size(), 0.0);
      for (std::size_t k = 0; k < v.size(); ++k) sum[k] += weights_[i] * static_cast<double>(v[k]);
    }
    return {sum.begin(), sum.end()};
  }

 private:
  const std::vector<std::unique_ptr<Checkpoint>>& ckpts_;
  const std::vector<double>& weights_;
};

json provenance(const std::vector<fs::path>& inputs, const std::vector<double>& weights) {
  json from = json::array();
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    json entry = {{"folder", inputs[i].string()}, {"weight", weights[i]}};
    if (fs::exists(inputs[i] / "trainer_state.json")) {
      const json state = read_json_file(inputs[i] / "trainer_state.json", "trainer state");
      if (state.contains("step")) entry["step"] = state["step"];
      if (state.contains("seed")) entry["seed"] = state["seed"];
    }
    from.push_back(entry);
  }
  return {{"averaged_from", from}};
}

}  // namespace

void average_folders(const std::vector<fs::path>& inputs, const fs::path& out, std::vector<double> weights) {
  if (inputs.size() < 2) throw Error("average: give at least two model folders (" + std::to_string(inputs.size()) + " given)");
  weights = normalised(std::move(weights), inputs.size());
  std::vector<std::unique_ptr<Checkpoint>> ckpts;
  for (const auto& in : inputs) {
    architecture(in);  // names the folder that is not a model folder
    if (fs::exists(out) && fs::equivalent(in, out)) throw Error("average: --out is the input folder " + in.string());
    ckpts.push_back(std::make_unique<Checkpoint>(in));
  }
  check_compatible(ckpts);

  const Checkpoint& first = *ckpts.front();
  std::set<fs::path> skipped(kTrainingFiles.begin(), kTrainingFiles.end());
  skipped.insert("model.safetensors");
  skipped.insert("model.safetensors.index.json");
  std::vector<TensorToWrite> tensors;
  for (const auto& name : first.names()) {
    skipped.insert(first.file_of(name).path().filename());
    tensors.push_back({name, first.tensor(name).shape, first.tensor(name).dtype});
  }
  fs::create_directories(out);
  for (const auto& entry : fs::directory_iterator(inputs.front()))
    if (entry.is_regular_file() && !skipped.count(entry.path().filename()))
      fs::copy_file(entry.path(), out / entry.path().filename(), fs::copy_options::overwrite_existing);
  const AveragingSource source(ckpts, weights);
  write_checkpoint(out, tensors, source, DType::F32, first.sharded() ? std::size_t{5} << 30 : 0, first.sharded());
  write_json_file(out / "averaged_from.json", provenance(inputs, weights));
}

}  // namespace uniwm::worldmodel
