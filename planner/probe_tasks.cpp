#include "planner/probe_tasks.h"

#include <filesystem>

#include "worldmodel/error.h"

namespace uniwm::planner {

std::vector<dataset::Episode> probe_tasks(const ProbeConfig& c, const char* diagnostic) {
  std::vector<dataset::Episode> eps;
  for (const auto& d : c.data) {
    const bool generated = std::filesystem::exists(std::filesystem::path(d) / "dataset.json");
    int taken = 0;
    for (auto& e : dataset::load_episodes(d)) {
      if (taken >= c.max_tasks) break;
      if (generated && dataset::in_test_split(e.trajectory, c.test_fraction, c.split_seed) == c.training_split) continue;
      if (e.steps() < 2) continue;
      eps.push_back(std::move(e));
      ++taken;
    }
  }
  if (eps.empty()) throw Error(std::string(diagnostic) + ": no usable trajectory (of two steps or more) in the given data");
  return eps;
}

}  // namespace uniwm::planner
