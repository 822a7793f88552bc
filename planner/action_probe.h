#pragma once
// Does the planner use what it sees to choose its move? Teacher-forced, one decision per recorded
// step (the current view is the recorded frame, no memory, greedy decoding as in evaluation),
// compared with the recorded action and with two blind predictors: straight ahead (1, 0, 0) and
// the per-dimension median of the recorded actions (the best constant for mean absolute error).
// A planner that ignores its inputs lands near the blind predictors; one that reads the views
// beats them, most of all on turning steps.
#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "planner/augmentation.h"
#include "planner/model_bundle.h"
#include "planner/probe_tasks.h"

namespace uniwm::planner {

// Predicted mass on either side of zero for one action dimension, summed over turning steps.
struct SideMass {
  double margin = 0.0;  // values within +-margin count as straight
  int steps = 0;
  int agrees = 0;       // steps with more mass on the recorded side than on the other
  double same = 0.0;    // summed mass on the recorded side
  double other = 0.0;
};

struct ActionProbe {
  int tasks = 0, steps = 0;
  int false_stops = 0;                             // Stop decoded before the goal
  Eigen::Vector3d error = Eigen::Vector3d::Zero();  // mean |predicted - recorded| per dimension (moves only)
  Eigen::Vector3d straight_error = Eigen::Vector3d::Zero();
  Eigen::Vector3d median_error = Eigen::Vector3d::Zero();
  int turn_steps = 0;        // recorded |dyaw| above turn_threshold
  int turn_sign_agrees = 0;  // ...where the predicted dyaw turns the same way
  // What the decoded turns cost: on turning steps, a decoded turn (|dyaw| above turn_threshold)
  // the other way; on straight steps (recorded |dyaw| below straight_threshold), a decoded turn
  // either way. Going straight everywhere scores 0 on both, so a planner that turns more often
  // than it turns right shows here before it shows in SR.
  int wrong_way_turns = 0;
  int straight_steps = 0;
  int false_turns = 0;
  double straight_threshold = 0.05;
  // On turning steps, teacher-forced on the recorded values of the dimensions before it: how
  // much of dyaw's predicted distribution lies beyond +-0.05 rad on the recorded turn's side and
  // on the other (given the recorded dx and dy), and the same for dy beyond +-0.02 step lengths
  // (given the recorded dx; steps whose recorded |dy| exceeds that). Whether the planner knows
  // the direction even when its most likely bin says straight, and at which token it decides.
  SideMass yaw_mass{0.05};
  SideMass lateral_mass{0.02};
  double turn_threshold = kTurningYaw;
  nlohmann::json to_json() const;
};

// direct_policy: the current view is the start view, as the direct-policy baseline sees it.
ActionProbe probe_actions(const ModelBundle& model, const ProbeConfig& config, bool direct_policy = false);

}  // namespace uniwm::planner
