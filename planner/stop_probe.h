#pragma once
// Does the planner recognise its goal? P(Stop) against moving (the decoder's grouped decision)
// on recorded tasks with the current view set to each of planner/goal_views.h: the goal view
// (Stop is right), the view one step before it (moving is right), a mid-path view, and, on
// generated datasets, a view rendered 0.15 m and 0.1 rad off the goal pose (inside the success
// radius: Stop is right). A planner that recognises its goal shows a clear gap between the
// first two; one that does not returns its base rate everywhere.
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "planner/model_bundle.h"
#include "planner/probe_tasks.h"

namespace uniwm::planner {


struct StopProbe {
  int tasks = 0, near_goal_views = 0;
  double at_goal = 0, before_goal = 0, mid_path = 0, near_goal = 0;  // mean P(Stop)
  nlohmann::json to_json() const;
};

StopProbe probe_stop(const ModelBundle& model, const ProbeConfig& config);

}  // namespace uniwm::planner
