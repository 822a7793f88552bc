#pragma once
// The gateway's episode bookkeeping: one VisitedSpace per running episode, opened by the
// episode's start, fed by its executed steps, written as OUT/<episode>.bt when it ends; each
// event yields the diagnostic to publish (visited voxels, coverage, revisits, path length).
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "gateway/visited_space.h"

namespace uniwm::gateway {

struct EpisodeDiagnostic {
  std::uint64_t episode = 0;
  std::string name;     // "uniwm-gateway/visited_space/<episode>"
  std::string message;  // "step 3", "episode ended; OUT/<episode>.bt"
  VisitedStats stats;
  std::vector<std::pair<std::string, std::string>> values() const;  // the stats as key/value text
};

class EpisodeTracker {
 public:
  EpisodeTracker(std::filesystem::path out_dir, double resolution);
  // A new episode at its start pose (metres); a repeated start begins it afresh.
  void start(std::uint64_t episode, double x, double y);
  // An executed step's pose; nothing for an unknown episode or a Stop (no motion). Throws
  // uniwm::Error for a non-finite pose, leaving the episode as it was.
  std::optional<EpisodeDiagnostic> step(std::uint64_t episode, int step, double x, double y, bool stop);
  // Writes the episode's .bt and forgets it; nothing for an unknown episode.
  std::optional<EpisodeDiagnostic> end(std::uint64_t episode);
  std::size_t running() const { return episodes_.size(); }

 private:
  EpisodeDiagnostic diagnostic(std::uint64_t episode, const std::string& message) const;

  std::filesystem::path out_;
  double resolution_;
  std::map<std::uint64_t, VisitedSpace> episodes_;
};

}  // namespace uniwm::gateway
