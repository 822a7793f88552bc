#include "worldmodel/model.h"

#include <cmath>
#include <algorithm>
#include <cstring>
#include <nlohmann/json.hpp>
#include <random>

#include "worldmodel/checkpoint.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/safetensors.h"

namespace uniwm::worldmodel {

namespace fs = std::filesystem;

std::string layer_tensor(int layer, const std::string& suffix) {
  return "model.layers." + std::to_string(layer) + "." + suffix;
}

void declare_model_tensors(const ModelConfig& c, ParameterSet& set) {
  const std::int64_t H = c.hidden_size, I = c.intermediate_size, V = c.vocab_size, KV = c.kv_dim();
  const std::int64_t heads = c.num_attention_heads, kv_heads = c.num_key_value_heads, d = c.head_dim();
  set.declare("model.embed_tokens.weight", {V, H});
  for (int l = 0; l < c.num_hidden_layers; ++l) {
    set.declare(layer_tensor(l, "input_layernorm.weight"), {H});
    set.declare(layer_tensor(l, "self_attn.q_proj.weight"), {H, H});
    set.declare(layer_tensor(l, "self_attn.k_proj.weight"), {KV, H});
    set.declare(layer_tensor(l, "self_attn.v_proj.weight"), {KV, H});
    set.declare(layer_tensor(l, "self_attn.o_proj.weight"), {H, H});
    set.declare(layer_tensor(l, "self_attn.q_norm.weight"), {heads, d});
    set.declare(layer_tensor(l, "self_attn.q_norm.bias"), {heads, d});
    set.declare(layer_tensor(l, "self_attn.k_norm.weight"), {kv_heads, d});
    set.declare(layer_tensor(l, "self_attn.k_norm.bias"), {kv_heads, d});
    set.declare(layer_tensor(l, "post_attention_layernorm.weight"), {H});
    set.declare(layer_tensor(l, "mlp.gate_proj.weight"), {I, H});
    set.declare(layer_tensor(l, "mlp.up_proj.weight"), {I, H});
    set.declare(layer_tensor(l, "mlp.down_proj.weight"), {H, I});
  }
  set.declare("model.norm.weight", {H});
  set.declare("lm_head.weight", {V, H});
}

Model::Model(ModelConfig config) : config_(std::move(config)) {
  config_.validate("model config");
  declare_model_tensors(config_, weights_);
  weights_.allocate();
}

Model Model::random(const ModelConfig& config, std::uint64_t seed, float std, float norm_jitter) {
  Model m(config);
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal(0.0f, std);
  std::normal_distribution<float> jitter(0.0f, 1.0f);
  for (const auto& t : m.weights_.tensors()) {
    auto values = m.weights_.tensor(t.name);
    const bool is_norm = t.name.find("norm") != std::string::npos;
    const bool is_bias = t.name.size() > 5 && t.name.compare(t.name.size() - 5, 5, ".bias") == 0;
    for (auto& v : values) {
      if (is_bias) v = norm_jitter * jitter(rng);
      else if (is_norm) v = 1.0f + norm_jitter * jitter(rng);
      else v = normal(rng);
    }
  }
  return m;
}

bool is_mapped_matrix(const std::string& name) {
  auto ends = [&](const char* tail) {
    const std::size_t n = std::strlen(tail);
    return name.size() >= n && name.compare(name.size() - n, n, tail) == 0;
  };
  return ends("_proj.weight") || name == "model.embed_tokens.weight" || name == "lm_head.weight";
}

namespace {

// A mapped tensor's elements are checked finite as stored (no widening), in parallel.
void check_finite(const TensorInfo& t, const std::string& file) {
  const std::size_t n = static_cast<std::size_t>(t.numel());
  std::int64_t bad = static_cast<std::int64_t>(n);  // the first non-finite element, n when none
  const std::byte* p = t.data.data();
#pragma omp parallel for schedule(static) reduction(min : bad)
  for (std::int64_t i = 0; i < static_cast<std::int64_t>(n); ++i) {
    bool finite = true;
    if (t.dtype == DType::F32) {
      std::uint32_t u;
      std::memcpy(&u, p + 4 * i, 4);
      finite = (u & 0x7f800000u) != 0x7f800000u;
    } else {
      std::uint16_t u;
      std::memcpy(&u, p + 2 * i, 2);
      finite = t.dtype == DType::BF16 ? (u & 0x7f80u) != 0x7f80u : (u & 0x7c00u) != 0x7c00u;
    }
    if (!finite && i < bad) bad = i;
  }
  if (bad < static_cast<std::int64_t>(n)) throw Error(file + ": tensor '" + t.name + "' holds a non-finite value at element " + std::to_string(bad));
}

}  // namespace

Model Model::load(const fs::path& dir, WeightStorage storage) {
  const ModelConfig config = ModelConfig::load(dir / "config.json");
  auto checkpoint = std::make_shared<const Checkpoint>(
      dir, storage == WeightStorage::Resident ? FileResidency::HugePages : FileResidency::PageCache);
  if (storage == WeightStorage::Owned) {
    Model m(config);
    for (const auto& t : m.weights_.tensors()) {
      const auto values = checkpoint->read_f32(t.name, t.shape);
      std::copy(values.begin(), values.end(), m.weights_.tensor(t.name).begin());
    }
    return m;
  }
  config.validate("model config");
  ParameterSet all;
  declare_model_tensors(config, all);
  Model m(config, MappedTag{});
  for (const auto& t : all.tensors())
    if (!is_mapped_matrix(t.name)) m.weights_.declare(t.name, t.shape);
  m.weights_.allocate();
  for (const auto& t : all.tensors()) {
    if (!is_mapped_matrix(t.name)) {
      const auto values = checkpoint->read_f32(t.name, t.shape);
      std::copy(values.begin(), values.end(), m.weights_.tensor(t.name).begin());
      continue;
    }
    checkpoint->expect_shape(t.name, t.shape);
    const TensorInfo& info = checkpoint->tensor(t.name);
    if (info.dtype == DType::I8) {  // weight-only int8: the scales are small, so they are copied (aligned)
      auto scales = std::make_shared<const std::vector<float>>(checkpoint->int8_row_scales(t.name, t.shape[0]));
      m.mapped_.emplace(t.name, WeightMatrix(DType::I8, info.data.data(), t.shape[0], t.shape[1], scales->data()));
      m.owners_.push_back(std::move(scales));
      continue;
    }
    if (!is_floating(info.dtype))
      throw Error(checkpoint->file_of(t.name).path().string() + ": tensor '" + t.name + "' has dtype " +
                  std::string(dtype_name(info.dtype)) + ", a floating type is needed");
    check_finite(info, checkpoint->file_of(t.name).path().string());
    m.mapped_.emplace(t.name, WeightMatrix(info.dtype, info.data.data(), t.shape[0], t.shape[1]));
  }
  m.checkpoint_ = std::move(checkpoint);
  m.storage_ = storage;
  return m;
}

void Model::set_matmul_precision(MatmulPrecision precision) {
  precision_ = runnable_precision(precision);
  for (auto& [name, m] : mapped_) m.set_precision(precision_);
}

ParameterSet& Model::weights() {
  if (checkpoint_) throw Error("model: the weights are mapped read-only from " + checkpoint_dir() + "; load it owned to train or save");
  return weights_;
}

const ParameterSet& Model::weights() const {
  if (checkpoint_) throw Error("model: the weights are mapped read-only from " + checkpoint_dir() + "; load it owned to train or save");
  return weights_;
}

std::string Model::checkpoint_dir() const { return checkpoint_ ? checkpoint_->dir().string() : std::string(); }

void Model::replace_matrices(const std::map<std::string, WeightMatrix>& views, std::shared_ptr<const void> owner,
                             const std::string& where) {
  ParameterSet declared;
  declare_model_tensors(config_, declared);
  const char* kEmbed = "model.embed_tokens.weight";
  const char* kHead = "lm_head.weight";
  int vocab = config_.vocab_size;
  for (const char* name : {kEmbed, kHead})
    if (views.count(name)) vocab = static_cast<int>(views.at(name).rows());
  for (const auto& [name, view] : views) {
    if (!declared.contains(name) || !is_mapped_matrix(name))
      throw Error(where + ": tensor '" + name + "' is not a matrix of this model");
    auto shape = declared.info(name).shape;
    if (name == kEmbed || name == kHead) shape[0] = vocab;
    if (view.rows() != shape[0] || view.cols() != shape[1])
      throw Error(where + ": tensor '" + name + "' has shape [" + std::to_string(view.rows()) + ", " + std::to_string(view.cols()) +
                  "], expected " + shape_to_string(shape));
  }
  if (vocab != config_.vocab_size && !(views.count(kEmbed) && views.count(kHead)))
    throw Error(where + ": the vocabulary is resized to " + std::to_string(vocab) + " but only one of '" + kEmbed + "' and '" +
                kHead + "' is given");
  if (!checkpoint_) {
    // Owned: a model of the new vocabulary size with every other tensor copied over.
    ModelConfig resized = config_;
    resized.vocab_size = vocab;
    Model m(resized);
    for (const auto& t : m.weights_.tensors()) {
      auto dst = m.weights_.tensor(t.name);
      if (views.count(t.name)) {
        const WeightMatrix& v = views.at(t.name);
        for (Eigen::Index r = 0; r < v.rows(); ++r) v.row_to(r, dst.data() + r * v.cols());
      } else {
        const auto src = weights_.tensor(t.name);
        std::copy(src.begin(), src.end(), dst.begin());
      }
    }
    *this = std::move(m);
    return;
  }
  for (const auto& [name, view] : views) mapped_.insert_or_assign(name, view);
  config_.vocab_size = vocab;
  owners_.push_back(std::move(owner));
}

WeightMatrix Model::matrix(const std::string& name) const {
  auto it = mapped_.find(name);
  if (it != mapped_.end()) return it->second;
  WeightMatrix owned(weights_.matrix(name));
  owned.set_precision(precision_);
  return owned;
}

std::span<const float> Model::tensor(const std::string& name) const { return weights_.tensor(name); }

void Model::save(const fs::path& dir, DType dtype, std::size_t shard_bytes) const {
  weights();  // throws for a mapped model
  fs::create_directories(dir);
  config_.save(dir / "config.json");
  // The owned buffer as a tensor source for the writer.
  struct Values final : TensorSource {
    const ParameterSet& set;
    explicit Values(const ParameterSet& s) : set(s) {}
    std::vector<float> read_f32(const std::string& name, const std::vector<std::int64_t>&) const override {
      const auto v = set.tensor(name);
      return {v.begin(), v.end()};
    }
  };
  std::vector<TensorToWrite> tensors;
  for (const auto& t : weights_.tensors()) tensors.push_back({t.name, t.shape});
  write_checkpoint(dir, tensors, Values(weights_), dtype, shard_bytes);
}

}  // namespace uniwm::worldmodel
