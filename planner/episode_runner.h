#pragma once
// One evaluation episode: a variant's rollout from a task's start to its goal, open loop or
// executed in the simulator, scored against the recorded trajectory. The typed record it
// returns is what the report aggregates, what trajectories.jsonl holds, and what the remote
// hooks publish (episode control, records).
#include <functional>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <vector>

#include "dataset/preprocess.h"
#include "planner/eval_variants.h"
#include "planner/interfaces.h"
#include "planner/metrics.h"
#include "planner/training_sequences.h"
#include "sim/generator.h"

namespace uniwm::planner {

struct EpisodeRecord {
  // Known when the episode starts.
  std::string dataset, trajectory, variant;
  int first_frame = 0;            // where in the trajectory it starts (benchmark v2 cuts several tasks from one)
  std::uint64_t episode = 0;      // the memory-store key (episode_id)
  double step_length = 1.0;       // metres per normalised unit
  dataset::Pose2 start;           // metres
  std::optional<dataset::Pose2> goal;  // metres; none for a navigation request without one
  // Filled when it ends.
  std::vector<dataset::Pose2> ground_truth, predicted;  // metres
  std::vector<RolloutStep> steps;  // actions normalised, imagined codes, timings
  bool success = false, stopped = false;
  bool view_failed = false;  // open loop, it ended at a step that imagined no view
  double ate = 0, final_distance = 0;
  Rpe rpe;
  int collisions = 0;  // closed loop
  std::vector<int> collision_steps;  // closed loop: the steps (1-based, into predicted) that ended in contact

  // The trajectories.jsonl line: dataset, trajectory, first_frame, variant, episode, success, ate,
  // ground_truth, predicted, actions (metres or "Stop"), imagined, step_seconds, stopped, and view_failed when it is true.
  nlohmann::json to_json() const;
};

// Observers of a running episode (the distributed system publishes what they see).
struct EpisodeHooks {
  std::function<void(const EpisodeRecord& started)> on_start;
  std::function<void(std::uint64_t episode, int step, const RolloutStep& s)> on_step;
  std::function<void(const EpisodeRecord& finished)> on_end;
};

// A variant's episode on one recorded trajectory. `generator` (the dataset's simulator
// settings) is needed for closed-loop variants; `images` encodes the simulator's views.
struct EpisodeTask {
  std::string dataset;
  const dataset::Episode& episode;
  const sim::GenerateConfig* generator = nullptr;
};

EpisodeRecord run_episode(const Variant& v, const EpisodeTask& task, Backbone& backbone, MemoryStore& store, CodeCache& codes,
                          const worldmodel::ImageTokenizer& images, const EpisodeHooks& hooks = {});

// A stable id for an episode of a variant on a dataset's trajectory (memory-store key, logs).
std::uint64_t episode_id(const std::string& dataset, const std::string& trajectory, const std::string& variant, int first_frame = 0);

}  // namespace uniwm::planner
