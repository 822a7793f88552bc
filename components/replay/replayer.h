#pragma once
// Republishes an MCAP recording of UniWM topics with their original DDS types (from each
// channel's dds_type metadata) and timing (log-time gaps divided by the rate).
#include <filesystem>
#include <set>
#include <string>

#include "components/common/participant.h"

namespace uniwm::components {

struct ReplayOptions {
  double rate = 1.0;                 // 2: twice as fast; 0: as fast as possible
  std::set<std::string> topics;      // empty: all
  double wait_for_readers_s = 2.0;   // up to this long for each topic to have a subscriber
};

struct ReplayStats {
  std::size_t messages = 0;
  std::size_t channels = 0;
  double seconds = 0;
  std::string cut;  // a recording its recorder was killed in: where its intact records end (replayed up to there)
};

ReplayStats replay_mcap(Participant& p, const std::filesystem::path& file, const ReplayOptions& options);

}  // namespace uniwm::components
