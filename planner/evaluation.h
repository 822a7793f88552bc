#pragma once
// `uniwm eval`: navigation (SR, ATE, RPE) of rollout variants per dataset, and imagination
// quality (SSIM/PSNR one-step and @5 open loop under ground-truth actions, with the tokenizer's
// reconstruction as the upper bound). Writes metrics.json, trajectories.jsonl, table.md and PNG
// trajectory overlays.
#include <functional>
#include <optional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "planner/episode_runner.h"
#include "planner/eval_variants.h"

namespace uniwm::planner {

struct EvalConfig {
  std::string model;
  std::string adapter;        // a PEFT LoRA adapter for the main model (run unmerged unless merge_adapter)
  bool merge_adapter = false;
  worldmodel::MatmulPrecision matmul = worldmodel::MatmulPrecision::F32;  // the main model's mapped BF16 matrices
  bool resident_weights = false;  // ModelLoadOptions::resident_weights
  std::vector<std::string> data;
  std::string out;
  std::string baseline;  // optional: a direct-policy model folder (trained with planner_only)
  // optional: the separate planner + world-model pair (trained with roles planner / world on
  // the same image tokenizer and data), evaluated as one more variant without memory
  std::string pair_planner, pair_world;
  // optional: a model trained with step_strategy predict_both, evaluated beside UniWM's
  // interleaved steps with the last memory variant (open loop, and closed loop when asked)
  std::string predict_both;
  std::vector<std::string> memory_modes = {"none", "intra", "intra+cross"};
  int max_steps = 10;
  int max_episodes = 20;        // per dataset (evaluation time)
  // Tasks of at most this many steps: a longer test trajectory is cut after it (start = frame
  // 0, goal = frame task_steps), as the paper's task-level rollouts of at most 10 steps. 0: the
  // whole trajectory is the task.
  int task_steps = 0;
  int image_episodes = 5;       // per dataset, for the imagination metrics
  int map_episodes = 3;         // per dataset and variant on generated datasets: maps/<dataset>_<variant>_<trajectory>.png
  double test_fraction = 0.1;   // datasets with a dataset.json (generated) use their test split
  bool training_split = false;  // ... or their training split (to calibrate decoding settings, never to report)
  std::uint64_t split_seed = 0;
  int threads = 2;
  bool closed_loop = true;      // also execute the last memory variant in the simulator (generated datasets)
  bool reuse_prefixes = true;   // the backbone may reuse an episode's prompt prefixes (RolloutConfig::reuse_prefixes)
  // Replace the models' uniwm.json decoding and memory settings (every model that plans); they
  // travel with each request, so remote runs use them as in-process ones do.
  worldmodel::DecodingOverrides decoding;
  // The image substep's sampling alone (temperature, top-k, top-p), after `decoding`: the
  // official code samples images at temperature 0.7, top-p 0.9 and decodes actions otherwise.
  worldmodel::DecodingOverrides image_decoding;
  memory::MemoryOverrides memory;
};

// Components to run the main model's variants through instead of in-process ones (the
// distributed system); null members fall back to the local implementations. The hooks see
// every episode and step of those variants as it happens (for publishing).
struct EvalComponents {
  Backbone* backbone = nullptr;
  MemoryStore* memory = nullptr;
  const worldmodel::ImageTokenizer* tokenizer = nullptr;
  EpisodeHooks hooks;
};

// `uniwm eval` and `uniwm navigate`: loads the models, then evaluates them.
nlohmann::json evaluate(const EvalConfig& config, const EvalComponents& components = {});
// The same with models already loaded (EvalModels::load applies the config's overrides).
nlohmann::json evaluate(const EvalConfig& config, const EvalModels& models, const EvalComponents& components = {});

}  // namespace uniwm::planner
