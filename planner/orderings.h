#pragma once
// The paper's claims as paired comparisons: two variants on the same tasks, the mean of their
// per-task differences in success and ATE with a 95 % bootstrap interval over the tasks.
// Pairing removes the tasks' own spread (an easy task tends to succeed under both), so a
// difference can be shown where the two variants' separate intervals overlap.
#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "planner/episode_runner.h"

namespace uniwm::planner {

// What a comparison needs of an episode: which task it was and how it ended.
struct TaskOutcome {
  std::string dataset, trajectory;
  int first_frame = 0;
  bool success = false;
  double ate = 0;

  static TaskOutcome of(const EpisodeRecord& r);
  // A trajectories.jsonl line; throws naming `where` (file:line) and the field at fault.
  static TaskOutcome from_json(const nlohmann::json& line, const std::string& where);
};

// An eval's trajectories.jsonl, by variant; throws naming the file and line of a bad record.
std::map<std::string, std::vector<TaskOutcome>> read_task_outcomes(const std::filesystem::path& jsonl);

constexpr int kPairedResamples = 10000;

// `a` against `b` on the tasks both ran, matched by dataset, trajectory and first frame:
// {"tasks", "sr_a", "sr_b", "sr_difference" (a - b) and its "sr_difference_ci95",
// "ate_difference" (b - a: above 0 when a's error is the lower) and its "ate_difference_ci95"}.
// Throws when no task is common to both or a side holds one task twice.
nlohmann::json compare_paired(const std::vector<TaskOutcome>& a, const std::vector<TaskOutcome>& b, std::uint64_t seed = 0,
                              int resamples = kPairedResamples);

// "holds" when the interval lies above 0, "reversed" when below, "not shown" when it spans 0.
std::string verdict(const nlohmann::json& ci95);

// The paper's orderings among the variants named, as (better, worse) pairs: each present
// variant of intra+cross > intra > none > direct policy against the next present one, and the
// first of them against the direct policy when others lie between;
// interleaving against predict-both with the same memory (open and closed loop); the unified
// model against the separate planner + world-model pair (both without memory).
std::vector<std::pair<std::string, std::string>> paper_orderings(const std::vector<std::string>& variants);

// `better` against `worse` as compare_paired gives it, named, with "sr_verdict" and "ate_verdict".
nlohmann::json ordering(const std::string& better, const std::vector<TaskOutcome>& b, const std::string& worse,
                        const std::vector<TaskOutcome>& w);

// Every paper ordering among the variants run, an array of ordering()s.
nlohmann::json orderings(const std::map<std::string, std::vector<EpisodeRecord>>& by_variant);

// The orderings as a Markdown table (empty when there are none).
std::string orderings_table(const nlohmann::json& orderings);

}  // namespace uniwm::planner
