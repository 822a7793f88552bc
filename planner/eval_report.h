#pragma once
// The evaluation's outputs from its typed episode records: per-variant metrics (SR, ATE, RPE,
// final distance, stops, timings, collisions), the pooled row over datasets, the Markdown table,
// trajectory overlays (PNG) and the files metrics.json, settings.json and table.md.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "planner/episode_runner.h"

namespace uniwm::planner {

// Means over a variant's episodes on one dataset, in episode order.
nlohmann::json variant_metrics(const std::vector<EpisodeRecord>& records, bool closed_loop);
// Every episode of a variant over all datasets, weighted by episode (the split as a whole).
nlohmann::json pooled_metrics(const nlohmann::json& metrics);
std::string markdown_table(const nlohmann::json& metrics, bool with_imagination);
// Ground truth (green) against predicted (red), up to six episodes.
// A variant name as part of a file name ("uniwm/intra+cross" -> "uniwm_intra_cross").
std::string file_safe(const std::string& variant);
void plot_overlays(const std::filesystem::path& png, const std::vector<EpisodeRecord>& records, const std::string& title);
// The PNG's file name for a dataset's variant ("trajectories_office_uniwm_intra_cross.png").
std::string overlay_file_name(const std::string& dataset, const std::string& variant);

// Writes metrics.json, settings.json (what produced the numbers) and table.md into `out`.
void write_report(const std::filesystem::path& out, const nlohmann::json& metrics, const nlohmann::json& settings,
                  bool with_imagination);

}  // namespace uniwm::planner
