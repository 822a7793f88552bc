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

#include "planner/model_bundle.h"
#include "planner/rollout.h"

namespace uniwm::planner {

struct EvalConfig {
  std::string model;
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
  double test_fraction = 0.1;   // datasets with a dataset.json (generated) use their test split
  bool training_split = false;  // ... or their training split (to calibrate decoding settings, never to report)
  std::uint64_t split_seed = 0;
  int threads = 2;
  bool closed_loop = true;      // also execute the last memory variant in the simulator (generated datasets)
  std::optional<worldmodel::BinChoice> bin_choice;  // overrides the models' decoding.bin_choice (in-process backbones)
  std::optional<double> stop_threshold;  // overrides the models' decoding.stop_threshold (in-process backbones)
};

// Components to run the main model's variants through instead of in-process ones (the
// distributed system); null members fall back to the local implementations. Observers see every
// step and episode as it happens (for publishing).
struct EvalComponents {
  Backbone* backbone = nullptr;
  MemoryStore* memory = nullptr;
  const worldmodel::ImageTokenizer* tokenizer = nullptr;
  std::function<void(const nlohmann::json& episode_start)> on_episode_start;
  std::function<void(std::uint64_t episode, int step, const RolloutStep& s)> on_step;
  std::function<void(const nlohmann::json& episode_record)> on_episode_end;
};

// A stable id for an episode of a variant on a dataset's trajectory (memory-store key, logs).
std::uint64_t episode_id(const std::string& dataset, const std::string& trajectory, const std::string& variant);

nlohmann::json evaluate(const EvalConfig& config, const EvalComponents& components = {});

}  // namespace uniwm::planner
