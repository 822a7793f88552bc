#include "planner/orderings.h"

#include <algorithm>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "planner/metrics.h"
#include "worldmodel/error.h"

namespace uniwm::planner {

using json = nlohmann::json;

TaskOutcome TaskOutcome::of(const EpisodeRecord& r) { return {r.dataset, r.trajectory, r.first_frame, r.success, r.ate}; }

TaskOutcome TaskOutcome::from_json(const json& line, const std::string& where) {
  auto field = [&](const char* name) -> const json& {
    if (!line.is_object() || !line.contains(name)) throw Error(where + ": not a trajectory record: field '" + std::string(name) + "' is missing");
    return line.at(name);
  };
  try {
    return {field("dataset").get<std::string>(), field("trajectory").get<std::string>(), field("first_frame").get<int>(),
            field("success").get<bool>(), field("ate").get<double>()};
  } catch (const json::type_error& e) {
    throw Error(where + ": not a trajectory record: " + e.what());
  }
}

std::map<std::string, std::vector<TaskOutcome>> read_task_outcomes(const std::filesystem::path& jsonl) {
  std::ifstream in(jsonl);
  if (!in) throw Error(jsonl.string() + ": cannot open");
  std::map<std::string, std::vector<TaskOutcome>> by_variant;
  std::string text;
  for (int n = 1; std::getline(in, text); ++n) {
    if (text.empty()) continue;
    const std::string where = jsonl.string() + ":" + std::to_string(n);
    const json line = json::parse(text, nullptr, false);
    if (line.is_discarded()) throw Error(where + ": not JSON");
    if (!line.is_object() || !line.contains("variant") || !line["variant"].is_string())
      throw Error(where + ": not a trajectory record: field 'variant' is missing");
    by_variant[line["variant"].get<std::string>()].push_back(TaskOutcome::from_json(line, where));
  }
  if (by_variant.empty()) throw Error(jsonl.string() + ": holds no trajectory record");
  return by_variant;
}

namespace {

std::string task_name(const TaskOutcome& t) { return t.dataset + "/" + t.trajectory + "@" + std::to_string(t.first_frame); }

std::map<std::string, const TaskOutcome*> by_task(const std::vector<TaskOutcome>& side, const char* which) {
  std::map<std::string, const TaskOutcome*> tasks;
  for (const TaskOutcome& t : side)
    if (!tasks.emplace(task_name(t), &t).second) throw Error(std::string("paired comparison: side ") + which + " holds task " + task_name(t) + " twice");
  return tasks;
}

json interval(const std::array<double, 2>& ci) { return json::array({ci[0], ci[1]}); }

}  // namespace

json compare_paired(const std::vector<TaskOutcome>& a, const std::vector<TaskOutcome>& b, std::uint64_t seed, int resamples) {
  const auto in_b = by_task(b, "b");
  by_task(a, "a");
  std::vector<double> sr_diff, ate_diff;
  double sr_a = 0, sr_b = 0;
  for (const TaskOutcome& t : a) {
    const auto it = in_b.find(task_name(t));
    if (it == in_b.end()) continue;
    sr_a += t.success;
    sr_b += it->second->success;
    sr_diff.push_back(static_cast<double>(t.success) - static_cast<double>(it->second->success));
    ate_diff.push_back(it->second->ate - t.ate);
  }
  if (sr_diff.empty()) throw Error("paired comparison: the two sides have no task in common (" + std::to_string(a.size()) + " and " +
                                   std::to_string(b.size()) + " tasks)");
  const double n = static_cast<double>(sr_diff.size());
  double ate_sum = 0;
  for (double d : ate_diff) ate_sum += d;
  return {{"tasks", sr_diff.size()},
          {"sr_a", sr_a / n},
          {"sr_b", sr_b / n},
          {"sr_difference", (sr_a - sr_b) / n},
          {"sr_difference_ci95", interval(bootstrap_ci95(sr_diff, seed, resamples))},
          {"ate_difference", ate_sum / n},
          {"ate_difference_ci95", interval(bootstrap_ci95(ate_diff, seed, resamples))}};
}

std::string verdict(const json& ci95) {
  const double lo = ci95.at(0).get<double>(), hi = ci95.at(1).get<double>();
  return lo > 0 ? "holds" : hi < 0 ? "reversed" : "not shown";
}

std::vector<std::pair<std::string, std::string>> paper_orderings(const std::vector<std::string>& variants) {
  auto present = [&](const std::string& v) { return std::find(variants.begin(), variants.end(), v) != variants.end(); };
  std::vector<std::pair<std::string, std::string>> pairs;
  std::vector<std::string> chain;
  for (const char* v : {"uniwm/intra+cross", "uniwm/intra", "uniwm/none", "direct-policy"})
    if (present(v)) chain.push_back(v);
  for (std::size_t i = 1; i < chain.size(); ++i) pairs.emplace_back(chain[i - 1], chain[i]);
  // The paper's headline, the fullest memory run against the direct policy, when the chain
  // joins them only through other variants.
  if (chain.size() > 2 && chain.back() == "direct-policy") pairs.emplace_back(chain.front(), chain.back());
  const std::string both = "predict-both/";
  for (const std::string& v : variants)
    if (v.rfind(both, 0) == 0 && present("uniwm/" + v.substr(both.size()))) pairs.emplace_back("uniwm/" + v.substr(both.size()), v);
  if (present("separate-pair") && present("uniwm/none")) pairs.emplace_back("uniwm/none", "separate-pair");
  return pairs;
}

json ordering(const std::string& better, const std::vector<TaskOutcome>& b, const std::string& worse, const std::vector<TaskOutcome>& w) {
  json c = compare_paired(b, w);
  c["better"] = better;
  c["worse"] = worse;
  c["sr_verdict"] = verdict(c["sr_difference_ci95"]);
  c["ate_verdict"] = verdict(c["ate_difference_ci95"]);
  return c;
}

json orderings(const std::map<std::string, std::vector<EpisodeRecord>>& by_variant) {
  std::vector<std::string> names;
  for (const auto& [name, records] : by_variant) names.push_back(name);
  auto outcomes = [&](const std::string& v) {
    std::vector<TaskOutcome> o;
    for (const EpisodeRecord& r : by_variant.at(v)) o.push_back(TaskOutcome::of(r));
    return o;
  };
  json all = json::array();
  for (const auto& [better, worse] : paper_orderings(names)) all.push_back(ordering(better, outcomes(better), worse, outcomes(worse)));
  return all;
}

std::string orderings_table(const json& orderings) {
  if (orderings.empty()) return "";
  std::ostringstream md;
  md << std::fixed << std::setprecision(3)
     << "| ordering (paired, same tasks) | tasks | SR | SR difference [95 % CI] | SR | ATE difference (m) [95 % CI] | ATE |\n"
        "|---|---|---|---|---|---|---|\n";
  for (const json& o : orderings) {
    const json &sr = o["sr_difference_ci95"], &ate = o["ate_difference_ci95"];
    md << "| " << o["better"].get<std::string>() << " > " << o["worse"].get<std::string>() << " | " << o["tasks"].get<int>() << " | "
       << o["sr_a"].get<double>() << " vs " << o["sr_b"].get<double>() << " | " << std::showpos << o["sr_difference"].get<double>() << " ["
       << sr[0].get<double>() << ", " << sr[1].get<double>() << "] | " << std::noshowpos << o["sr_verdict"].get<std::string>() << " | "
       << std::showpos << o["ate_difference"].get<double>() << " [" << ate[0].get<double>() << ", " << ate[1].get<double>() << "] | "
       << std::noshowpos << o["ate_verdict"].get<std::string>() << " |\n";
  }
  return md.str();
}

}  // namespace uniwm::planner
