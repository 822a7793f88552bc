#include "worldmodel/optimizer.h"

#include <algorithm>
#include <cmath>
#include <vector>
#include <numbers>
#include <string>

#include "worldmodel/error.h"
#include "worldmodel/safetensors.h"

namespace uniwm::worldmodel {

AdamW::AdamW(const ParameterSet& params, AdamWConfig config)
    : config_(config), m_(params.zeros_like()), v_(params.zeros_like()) {}

float AdamW::lr_at(int step) const {
  if (config_.warmup_steps > 0 && step < config_.warmup_steps)
    return config_.lr * static_cast<float>(step + 1) / static_cast<float>(config_.warmup_steps);
  if (config_.total_steps <= config_.warmup_steps) return config_.lr;
  const double progress = std::min(1.0, static_cast<double>(step - config_.warmup_steps) /
                                            static_cast<double>(config_.total_steps - config_.warmup_steps));
  const double cosine = 0.5 * (1.0 + std::cos(std::numbers::pi * progress));
  return static_cast<float>(config_.lr * (config_.min_lr_ratio + (1.0 - config_.min_lr_ratio) * cosine));
}

namespace {
// The element-wise passes run in parallel over fixed chunks, so every element and every partial
// sum is the same for any thread count.
constexpr std::size_t kChunk = 16384;
}  // namespace

double global_norm(const ParameterSet& grads) {
  const auto g = grads.values();
  const std::size_t chunks = (g.size() + kChunk - 1) / kChunk;
  std::vector<double> partial(chunks, 0.0);
#pragma omp parallel for schedule(static)
  for (std::size_t c = 0; c < chunks; ++c) {
    double s = 0.0;
    for (std::size_t i = c * kChunk; i < std::min(g.size(), (c + 1) * kChunk); ++i) s += static_cast<double>(g[i]) * g[i];
    partial[c] = s;
  }
  double s = 0.0;
  for (double p : partial) s += p;
  return std::sqrt(s);
}

void scale_in_place(ParameterSet& grads, float factor) {
  auto g = grads.values();
#pragma omp parallel for schedule(static) if (g.size() >= kChunk)
  for (std::size_t i = 0; i < g.size(); ++i) g[i] *= factor;
}

void zero(ParameterSet& grads) {
  auto g = grads.values();
#pragma omp parallel for schedule(static) if (g.size() >= kChunk)
  for (std::size_t i = 0; i < g.size(); ++i) g[i] = 0.0f;
}

double AdamW::step(ParameterSet& params, const ParameterSet& grads) {
  if (grads.size() != params.size() || m_.size() != params.size()) throw Error("AdamW: gradient layout does not match the parameters");
  const double norm = global_norm(grads);
  if (!std::isfinite(norm)) {
    for (const auto& info : grads.tensors())
      for (float g : grads.tensor(info.name))
        if (!std::isfinite(g)) throw Error("AdamW: gradient of '" + info.name + "' is not finite");
  }
  const float clip = (config_.clip_norm > 0 && norm > config_.clip_norm) ? static_cast<float>(config_.clip_norm / norm) : 1.0f;
  const float lr = lr_at(step_);
  ++step_;
  const float b1 = config_.beta1, b2 = config_.beta2;
  const float c1 = 1.0f - std::pow(b1, static_cast<float>(step_));
  const float c2 = 1.0f - std::pow(b2, static_cast<float>(step_));
  for (const auto& info : params.tensors()) {
    const bool decay = info.shape.size() >= 2;  // matrices decay; norms and biases do not
    // Four distinct buffers, and the settings in locals: the loop vectorises.
    float* __restrict p = params.tensor(info.name).data();
    const float* __restrict g = grads.tensor(info.name).data();
    float* __restrict m = m_.tensor(info.name).data();
    float* __restrict v = v_.tensor(info.name).data();
    const std::size_t n = params.tensor(info.name).size();
    const float decay_rate = decay ? config_.weight_decay : 0.0f, eps = config_.eps;
#pragma omp parallel for simd schedule(static) if (n >= kChunk)
    for (std::size_t i = 0; i < n; ++i) {
      const float gi = g[i] * clip;
      m[i] = b1 * m[i] + (1.0f - b1) * gi;
      v[i] = b2 * v[i] + (1.0f - b2) * gi * gi;
      const float update = (m[i] / c1) / (std::sqrt(v[i] / c2) + eps);
      p[i] -= lr * (update + decay_rate * p[i]);
    }
  }
  return norm;
}

void AdamW::save(const std::filesystem::path& path) const {
  SafetensorsWriter w;
  w.set_metadata("uniwm.optimizer", "adamw");
  w.set_metadata("step", std::to_string(step_));
  for (const auto& info : m_.tensors()) {
    w.add_f32(info.name + ".exp_avg", info.shape, m_.tensor(info.name));
    w.add_f32(info.name + ".exp_avg_sq", info.shape, v_.tensor(info.name));
  }
  w.write(path);
}

void AdamW::load(const std::filesystem::path& path) {
  const SafetensorsFile f(path);
  auto it = f.metadata().find("step");
  if (it == f.metadata().end()) throw Error(path.string() + ": metadata field 'step' is missing");
  ParameterSet m = m_.zeros_like(), v = v_.zeros_like();
  for (const auto& info : m_.tensors()) {
    for (auto [suffix, dst] : {std::pair{".exp_avg", &m}, std::pair{".exp_avg_sq", &v}}) {
      const std::string name = info.name + suffix;
      f.expect_shape(name, info.shape);
      const auto values = f.read_f32(name);
      std::copy(values.begin(), values.end(), dst->tensor(info.name).begin());
    }
  }
  m_ = std::move(m);
  v_ = std::move(v);
  step_ = std::stoi(it->second);
}

}  // namespace uniwm::worldmodel
