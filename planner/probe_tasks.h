#pragma once
// The recorded tasks a planner diagnostic runs on: start = first frame, goal = last, the first
// `max_tasks` trajectories (by name) of each dataset, on generated datasets from their test split
// (or their training split when asked).
#include <cstdint>
#include <string>
#include <vector>

#include "dataset/preprocess.h"

namespace uniwm::planner {

struct ProbeConfig {
  std::vector<std::string> data;
  double test_fraction = 0.1;
  std::uint64_t split_seed = 0;
  bool training_split = false;  // generated datasets: their training split instead of the test split
  int max_tasks = 40;           // per dataset, the first ones by name
};

// Trajectories of two steps or more; throws naming the data when none is usable.
std::vector<dataset::Episode> probe_tasks(const ProbeConfig& config, const char* diagnostic);

}  // namespace uniwm::planner
