#include "gateway/episode_tracker.h"

#include <cmath>

#include "worldmodel/error.h"

namespace uniwm::gateway {

std::vector<std::pair<std::string, std::string>> EpisodeDiagnostic::values() const {
  return {{"poses", std::to_string(stats.poses)},
          {"revisits", std::to_string(stats.revisits)},
          {"visited_voxels", std::to_string(stats.visited_voxels)},
          {"coverage_m2", std::to_string(stats.coverage_m2)},
          {"path_length_m", std::to_string(stats.path_length_m)}};
}

EpisodeTracker::EpisodeTracker(std::filesystem::path out_dir, double resolution) : out_(std::move(out_dir)), resolution_(resolution) {}

void EpisodeTracker::start(std::uint64_t episode, double x, double y) {
  auto& v = episodes_.insert_or_assign(episode, VisitedSpace(resolution_)).first->second;
  v.add_pose(x, y);
}

std::optional<EpisodeDiagnostic> EpisodeTracker::step(std::uint64_t episode, int step, double x, double y, bool stop) {
  auto it = episodes_.find(episode);
  if (it == episodes_.end() || stop) return std::nullopt;
  if (!std::isfinite(x) || !std::isfinite(y))
    throw Error("trajectory record of episode " + std::to_string(episode) + " step " + std::to_string(step) + ": pose is not finite");
  it->second.add_pose(x, y);
  return diagnostic(episode, "step " + std::to_string(step));
}

std::optional<EpisodeDiagnostic> EpisodeTracker::end(std::uint64_t episode) {
  auto it = episodes_.find(episode);
  if (it == episodes_.end()) return std::nullopt;
  const auto path = out_ / (std::to_string(episode) + ".bt");
  it->second.write_bt(path);
  EpisodeDiagnostic d = diagnostic(episode, "episode ended; " + path.string());
  episodes_.erase(it);
  return d;
}

EpisodeDiagnostic EpisodeTracker::diagnostic(std::uint64_t episode, const std::string& message) const {
  return {episode, "uniwm-gateway/visited_space/" + std::to_string(episode), message, episodes_.at(episode).stats()};
}

}  // namespace uniwm::gateway
