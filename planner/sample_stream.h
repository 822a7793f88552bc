#pragma once
// The training samples of `uniwm train`, as a stream indexed by draw: planner and world-model
// samples from seeded per-epoch orders of the whole trajectories and (goal relabelling) their
// sub-segments, with the configured augmentation applied (Stop contrast, current-view code
// noise, views rendered off the recorded path, the model's own imagined views). Every random choice comes from the seed, the
// draw index and a salt of its own (below), so a resumed run draws exactly what the
// uninterrupted one would have, and adding a choice never shifts another.
#include <cstdint>
#include <map>
#include <optional>
#include <random>
#include <vector>

#include "dataset/preprocess.h"
#include "planner/imagined_views.h"
#include "planner/sim_views.h"
#include "planner/trainer.h"
#include "planner/training_sequences.h"

namespace uniwm::planner {

// The salts of the stream's random choices. Their values are part of the format of a training
// run: changing one changes every model trained with it.
enum class SampleSalt : std::uint64_t {
  PlannerOrder = 1,
  WorldOrder = 2,
  PlannerSubgoalPool = 11,  // whether a planner draw comes from the relabelled sub-segments
  WorldSubgoalPool = 12,
  PlannerSubgoalOrder = 21,
  WorldSubgoalOrder = 22,
  PlannerCodeNoise = 31,
  WorldCodeNoise = 32,
  OffPathView = 41,
  ImaginedPool = 51,   // whether a planner draw takes an imagined current view
  ImaginedOrder = 52,
  ImaginedWorldPool = 53,  // whether a world-model draw does
  ImaginedWorldOrder = 54,
  StopContrast = 61,
};

// Adds a planner sample to a pool: a turning step's (|dyaw| > kTurningYaw, not Stop)
// `turn_repeats` times, any other once (Augmentation::turn_repeats).
void add_planner_sample(std::vector<dataset::PlannerSample>& pool, const dataset::PlannerSample& s, int turn_repeats);

class SampleStream {
 public:
  SampleStream(const TrainConfig& config, const ModelBundle& bundle, const std::vector<dataset::Episode>& episodes);
  bool has_planner_samples() const { return !plan_.empty(); }
  bool has_world_samples() const { return !world_.empty(); }
  // The sequence of global draw k (step x batch + b), from the world pool or the planner pool.
  TrainingSequence next(long k, bool world);

 private:
  bool trains_world_target(const dataset::WorldModelSample& s) const;  // TrainConfig::world_target_at_goal
  TrainingSequence world_sequence_at(long draw);
  TrainingSequence planner_sequence_at(long draw);
  std::size_t pick(std::size_t n, long draw, SampleSalt salt);
  std::mt19937_64 draw_rng(long draw, SampleSalt salt) const;
  bool from_subgoal_pool(long draw, SampleSalt salt, bool pool_empty);
  void contrast_stop(dataset::PlannerSample& s, long draw);
  CurrentOverride noisy_current(const dataset::Episode& e, int current, int start, long draw, SampleSalt salt);
  std::optional<CurrentOverride> off_path_view(dataset::PlannerSample& s, long draw);
  bool from_imagined_pool(long draw, SampleSalt salt, bool pool_empty) const;

  const TrainConfig& c_;
  const ModelBundle& bundle_;
  bool relabel_, both_in_one_, outcome_;
  std::vector<dataset::PlannerSample> plan_, plan_sub_;
  // Planner and world-model samples of the tasks with imagined views, at frames after the start
  // (whole tasks: the views were imagined from each task's first frame).
  std::vector<dataset::PlannerSample> plan_imagined_;
  std::vector<dataset::WorldModelSample> world_imagined_;
  ImaginedViews imagined_;
  std::vector<dataset::WorldModelSample> world_, world_sub_;
  worldmodel::RowMatrix distance_;
  std::vector<std::vector<int>> neighbours_;
  CodeCache codes_;
  SimViews views_;
  struct Order {
    std::size_t n = 0;
    int epoch = -1;
    std::vector<std::size_t> idx;
  };
  std::map<SampleSalt, Order> orders_;  // one permutation per salt, rebuilt per epoch
};

}  // namespace uniwm::planner
