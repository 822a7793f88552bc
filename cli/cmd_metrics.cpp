// uniwm metrics image A.png B.png: SSIM and PSNR of two images of equal size.
// uniwm metrics paired A/trajectories.jsonl B/trajectories.jsonl: two evaluations' variants
// compared task by task (a paired bootstrap of the differences in SR and ATE).
#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "planner/metrics.h"
#include "planner/orderings.h"
#include "worldmodel/error.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::cli {

namespace {

// Every variant both files ran, or the one pair --variants names.
std::vector<std::pair<std::string, std::string>> variant_pairs(const std::map<std::string, std::vector<planner::TaskOutcome>>& a,
                                                               const std::map<std::string, std::vector<planner::TaskOutcome>>& b,
                                                               const std::vector<std::string>& named, const std::string& file_a,
                                                               const std::string& file_b) {
  if (!named.empty()) {
    if (!a.count(named[0])) throw Error(file_a + ": holds no variant '" + named[0] + "'");
    if (!b.count(named[1])) throw Error(file_b + ": holds no variant '" + named[1] + "'");
    return {{named[0], named[1]}};
  }
  std::vector<std::pair<std::string, std::string>> pairs;
  for (const auto& [variant, outcomes] : a)
    if (b.count(variant)) pairs.emplace_back(variant, variant);
  if (pairs.empty()) throw UsageError("metrics paired: " + file_a + " and " + file_b + " share no variant name (name one pair with --variants A B)");
  return pairs;
}

void add_paired_command(CLI::App& group, Action& run) {
  auto* cmd = group.add_subcommand("paired",
                                   "Compare two evaluations' trajectories.jsonl task by task: SR and ATE differences (A - B) with 95 % paired "
                                   "bootstrap intervals (10,000 resamples, seed 0), as a Markdown table or --json");
  auto a = std::make_shared<std::string>(), b = std::make_shared<std::string>();
  auto variants = std::make_shared<std::vector<std::string>>();
  auto as_json = std::make_shared<bool>(false);
  cmd->add_option("a", *a, "A's trajectories.jsonl")->required()->check(CLI::ExistingFile);
  cmd->add_option("b", *b, "B's trajectories.jsonl")->required()->check(CLI::ExistingFile);
  cmd->add_option("--variants", *variants, "A's variant and B's (default: every variant name both ran)")->expected(2);
  cmd->add_flag("--json", *as_json, "print the comparisons as JSON");
  cmd->callback([&run, a, b, variants, as_json] {
    run = [a, b, variants, as_json] {
      const auto in_a = planner::read_task_outcomes(*a), in_b = planner::read_task_outcomes(*b);
      nlohmann::json all = nlohmann::json::array();
      for (const auto& [va, vb] : variant_pairs(in_a, in_b, *variants, *a, *b))
        all.push_back(planner::ordering("A:" + va, in_a.at(va), "B:" + vb, in_b.at(vb)));
      std::cout << (*as_json ? all.dump(2) + "\n" : planner::orderings_table(all));
    };
  });
}

}  // namespace

void add_metrics_commands(CLI::App& app, Action& run) {
  auto* group = app.add_subcommand("metrics", "Metrics: image (SSIM, PSNR), paired (two evaluations task by task)");
  group->require_subcommand(1);
  auto* cmd = group->add_subcommand("image", "Print {\"ssim\": ..., \"psnr\": ...} for two images of equal size");
  auto a = std::make_shared<std::string>(), b = std::make_shared<std::string>();
  cmd->add_option("a", *a, "first image")->required();
  cmd->add_option("b", *b, "second image")->required();
  cmd->callback([&run, a, b] {
    run = [a, b] {
      const cv::Mat ia = worldmodel::read_image(*a), ib = worldmodel::read_image(*b);
      const double p = planner::psnr(ia, ib);
      nlohmann::json j = {{"ssim", planner::ssim(ia, ib)}};
      // JSON has no infinity: identical images report psnr null and identical true.
      j["psnr"] = std::isinf(p) ? nlohmann::json(nullptr) : nlohmann::json(p);
      if (std::isinf(p)) j["identical"] = true;
      std::cout << j.dump() << "\n";
    };
  });
  add_paired_command(*group, run);
}

}  // namespace uniwm::cli
