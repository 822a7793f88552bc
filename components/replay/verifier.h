#pragma once
// `uniwm replay --verify`: re-issues the planner's recorded backbone and memory requests (with
// their recorded K/V blocks, in recorded order) to fresh uniwm-backbone and uniwm-memory nodes
// and compares every reply (status, tokens, bank size, K/V bit for bit) with the recorded one.
#include <filesystem>
#include <string>
#include <vector>

#include "components/common/participant.h"

namespace uniwm::components {

struct VerifyReport {
  std::size_t requests = 0;    // re-issued
  std::size_t identical = 0;
  std::size_t skipped = 0;     // the recording lacks the request's K/V or reply (bulk topics are recorded best effort)
  std::vector<std::string> differences;  // one line each
  std::string cut;  // a recording its recorder was killed in: where its intact records end (verified up to there)
};

VerifyReport verify_recording(Participant& p, const std::filesystem::path& file, double timeout_s);

}  // namespace uniwm::components
