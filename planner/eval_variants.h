#pragma once
// What `uniwm eval` compares: the models it loads (UniWM, and optionally the direct-policy
// baseline, the separate planner + world-model pair and a predict-both model), with the
// command line's decoding and memory overrides applied once, and the variants built from them
// (a name, the model that plans, the rollout settings whole, open or closed loop).
#include <optional>
#include <string>
#include <vector>

#include "planner/model_bundle.h"
#include "planner/rollout.h"

namespace uniwm::planner {

struct EvalConfig;

struct EvalModels {
  ModelBundle main;
  std::optional<ModelBundle> baseline, pair_planner, pair_world, predict_both;
  // Loads every model the config names, checks them against each other and applies the
  // overrides (decoding to every model that plans, memory to those with memory); throws
  // UsageError naming the option at fault.
  static EvalModels load(const EvalConfig& config);
};

// Applies a config's overrides to one model and checks the result (memory layers inside the
// model, decoding values in range); `who` names the model in errors.
void apply_overrides(ModelBundle& model, const EvalConfig& config, const std::string& who);

struct Variant {
  std::string name;
  const ModelBundle* bundle = nullptr;  // the model that plans
  RolloutConfig config;
  bool closed_loop = false;             // execute in the simulator (generated datasets only)
  const ModelBundle* world = nullptr;   // the separate pair: imagined views from this model
};

// The rollout settings of a model: its memory and decoding settings whole, its step strategy.
RolloutConfig rollout_config(const ModelBundle& model, MemoryMode memory, int max_steps);

std::vector<Variant> build_variants(const EvalConfig& config, const EvalModels& models);

}  // namespace uniwm::planner
