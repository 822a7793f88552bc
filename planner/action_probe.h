#pragma once
// Does the planner use what it sees to choose its move? Teacher-forced, one decision per recorded
// step (the current view is the recorded frame, no memory, greedy decoding as in evaluation),
// compared with the recorded action and with two blind predictors: straight ahead (1, 0, 0) and
// the per-dimension median of the recorded actions (the best constant for mean absolute error).
// A planner that ignores its inputs lands near the blind predictors; one that reads the views
// beats them, most of all on turning steps.
#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "planner/model_bundle.h"
#include "planner/probe_tasks.h"

namespace uniwm::planner {

struct ActionProbe {
  int tasks = 0, steps = 0;
  int false_stops = 0;                             // Stop decoded before the goal
  Eigen::Vector3d error = Eigen::Vector3d::Zero();  // mean |predicted - recorded| per dimension (moves only)
  Eigen::Vector3d straight_error = Eigen::Vector3d::Zero();
  Eigen::Vector3d median_error = Eigen::Vector3d::Zero();
  int turn_steps = 0;        // recorded |dyaw| above turn_threshold
  int turn_sign_agrees = 0;  // ...where the predicted dyaw turns the same way
  // ...where the predicted dyaw distribution (teacher-forced on the recorded dx, dy) holds more
  // mass on the recorded turn's side than on the other, beyond +-turn_mass_margin: whether the
  // planner knows the direction even when its most likely bin says straight.
  int turn_mass_steps = 0;  // recorded turns, false stops included
  int turn_mass_agrees = 0;
  double turn_mass_margin = 0.05;
  double turn_side_mass = 0.0;   // mean mass on the recorded turn's side (turning steps)
  double other_side_mass = 0.0;  // mean mass on the other side
  double turn_threshold = 0.15;
  nlohmann::json to_json() const;
};

// direct_policy: the current view is the start view, as the direct-policy baseline sees it.
ActionProbe probe_actions(const ModelBundle& model, const ProbeConfig& config, bool direct_policy = false);

}  // namespace uniwm::planner
