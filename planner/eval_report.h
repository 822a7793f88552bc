#pragma once
// The evaluation's outputs from its typed episode records: per-variant metrics (SR, ATE, RPE,
// final distance, stops, timings, collisions), the pooled row over datasets, the Markdown table,
// trajectory overlays (PNG) and the files metrics.json, settings.json and table.md.
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "planner/episode_runner.h"

namespace uniwm::planner {

// metrics.json's entry that holds the paper's orderings (planner/orderings.h), beside the datasets.
constexpr const char* kOrderingsKey = "orderings";

// Means over a variant's episodes on one dataset, in episode order, with 95 % bootstrap
// intervals of SR and ATE (sr_ci95, ate_ci95).
nlohmann::json variant_metrics(const std::vector<EpisodeRecord>& records, bool closed_loop);
// Every episode of a variant over all datasets, weighted by episode (the split as a whole);
// the intervals come from the records of every dataset, by variant name.
nlohmann::json pooled_metrics(const nlohmann::json& metrics);
void add_pooled_intervals(nlohmann::json& pooled, const std::map<std::string, std::vector<EpisodeRecord>>& records_by_variant);
std::string markdown_table(const nlohmann::json& metrics, bool with_imagination);
// A variant name as part of a file name ("uniwm/intra+cross" -> "uniwm_intra_cross").
std::string file_safe(const std::string& variant);
// Ground truth (green) against predicted (red), up to six episodes.
void plot_overlays(const std::filesystem::path& png, const std::vector<EpisodeRecord>& records, const std::string& title);
// The PNG's file name for a dataset's variant ("trajectories_office_uniwm_intra_cross.png").
std::string overlay_file_name(const std::string& dataset, const std::string& variant);

// Writes metrics.json, settings.json (what produced the numbers) and table.md into `out`.
void write_report(const std::filesystem::path& out, const nlohmann::json& metrics, const nlohmann::json& settings,
                  bool with_imagination);

}  // namespace uniwm::planner
