#pragma once
// AdamW with decoupled weight decay (matrices only), global-norm gradient clipping, a linear
// warmup + cosine learning-rate schedule, and helpers for gradient accumulation.
#include <filesystem>

#include "worldmodel/parameters.h"

namespace uniwm::worldmodel {

struct AdamWConfig {
  float lr = 3e-4f;
  float beta1 = 0.9f;
  float beta2 = 0.95f;
  float eps = 1e-8f;
  float weight_decay = 0.01f;
  float clip_norm = 1.0f;  // <= 0: no clipping
  int warmup_steps = 0;
  int total_steps = 0;     // 0: constant after warmup
  float min_lr_ratio = 0.1f;
};

class AdamW {
 public:
  AdamW(const ParameterSet& params, AdamWConfig config);

  const AdamWConfig& config() const { return config_; }
  int steps_taken() const { return step_; }
  float lr_at(int step) const;  // schedule, step counted from 0

  // One update from the (already accumulated and averaged) gradients. Returns the gradient's
  // global norm before clipping. Throws if a gradient is not finite, leaving params untouched.
  double step(ParameterSet& params, const ParameterSet& grads);

  // Moments and step count, for resuming.
  void save(const std::filesystem::path& path) const;
  void load(const std::filesystem::path& path);

 private:
  AdamWConfig config_;
  ParameterSet m_, v_;
  int step_ = 0;
};

double global_norm(const ParameterSet& grads);
void scale_in_place(ParameterSet& grads, float factor);
void zero(ParameterSet& grads);

}  // namespace uniwm::worldmodel
