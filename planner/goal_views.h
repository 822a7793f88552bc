#pragma once
// The views the goal diagnostics set against a recorded task's goal view (start = first frame,
// goal = last): the view one step before the goal (moving is right), a mid-path view and, on
// generated datasets, a view rendered 0.15 m and 0.1 rad off the goal pose (inside the success
// radius: Stop is right), with the goal pose itself rendered anew as the control, and the two
// parts of that offset alone: 0.15 m at the goal's heading, and 0.1 rad at the goal's position.
#include <optional>

#include <opencv2/core.hpp>

#include "dataset/preprocess.h"
#include "planner/sim_views.h"

namespace uniwm::planner {

struct GoalViews {
  cv::Mat goal, before, mid;             // recorded frames, 8-bit BGR
  std::optional<cv::Mat> near, rendered_goal, near_shifted, near_turned;  // generated datasets only
};

// Reads the recorded frames and renders the near-goal views; throws naming a frame it cannot read.
GoalViews goal_views(SimViews& sim, const dataset::Episode& task);

}  // namespace uniwm::planner
