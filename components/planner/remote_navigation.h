#pragma once
// Runs benchmark episodes through the distributed system: the rollout engine (planner/) with
// the remote tokenizer, backbone and memory store, publishing episode control, one trajectory
// record and pose per step (rt/uniwm/pose, a ROS 2 geometry_msgs/PoseStamped topic).
// `uniwm navigate --remote` and the uniwm-planner node both call this.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "components/common/participant.h"
#include "planner/evaluation.h"

namespace uniwm::components {

struct RemoteNavigationOptions {
  ParticipantOptions participant;
  double discovery_seconds = 30;  // wait this long for each server at the start
  double call_timeout_seconds = 120;
  double resend_seconds = 5;
};

void add_remote_options(CLI::App& cmd, RemoteNavigationOptions& o);
nlohmann::json navigate_remote(const planner::EvalConfig& config, const RemoteNavigationOptions& options);

}  // namespace uniwm::components
