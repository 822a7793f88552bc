#include "planner/eval_report.h"

#include <algorithm>
#include <iomanip>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "planner/orderings.h"
#include "worldmodel/atomic_write.h"
#include "worldmodel/json_file.h"

namespace uniwm::planner {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
void add_intervals(json& m, const std::vector<EpisodeRecord>& records) {
  std::vector<double> success, ate;
  for (const EpisodeRecord& r : records) success.push_back(r.success), ate.push_back(r.ate);
  const auto sr = bootstrap_ci95(success), a = bootstrap_ci95(ate);
  m["sr_ci95"] = {sr[0], sr[1]};
  m["ate_ci95"] = {a[0], a[1]};
}
}  // namespace

json variant_metrics(const std::vector<EpisodeRecord>& records, bool closed_loop) {
  double sr = 0, ate_sum = 0, rpe_t = 0, rpe_r = 0, secs = 0, steps = 0, final_dist = 0, collisions = 0, stopped = 0;
  for (const EpisodeRecord& r : records) {
    sr += r.success;
    stopped += r.stopped;
    ate_sum += r.ate;
    rpe_t += r.rpe.translation;
    rpe_r += r.rpe.rotation;
    final_dist += r.final_distance;
    collisions += r.collisions;
    double episode_secs = 0;
    for (const auto& s : r.steps) episode_secs += s.seconds;
    secs += episode_secs;
    steps += static_cast<double>(r.steps.size());
  }
  const double n = static_cast<double>(records.size());
  json m = {{"episodes", records.size()}, {"sr", sr / n}, {"ate", ate_sum / n}, {"rpe_translation", rpe_t / n},
            {"rpe_rotation", rpe_r / n}, {"final_distance", final_dist / n}, {"stopped", stopped / n},
            {"seconds_per_step", steps > 0 ? secs / steps : 0}, {"seconds_per_trajectory", secs / n}};
  if (closed_loop) m["collisions_per_episode"] = collisions / n;
  add_intervals(m, records);
  return m;
}

void add_pooled_intervals(json& pooled, const std::map<std::string, std::vector<EpisodeRecord>>& records_by_variant) {
  for (const auto& [variant, records] : records_by_variant)
    if (pooled.contains(variant)) add_intervals(pooled[variant], records);
}

json pooled_metrics(const json& metrics) {
  json pooled = json::object();
  for (auto it = metrics.begin(); it != metrics.end(); ++it) {
    if (it.key() == kOrderingsKey) continue;
    for (auto v = it.value().begin(); v != it.value().end(); ++v) {
      if (v.key() == "imagination") continue;
      json& p = pooled[v.key()];
      if (p.is_null()) p = json::object();
      const double n = v.value()["episodes"].get<double>();
      p["episodes"] = p.value("episodes", 0) + static_cast<int>(n);
      for (const char* k : {"sr", "ate", "rpe_translation", "rpe_rotation", "final_distance", "stopped", "seconds_per_trajectory",
                            "collisions_per_episode"})
        if (v.value().contains(k)) p[std::string("sum_") + k] = p.value(std::string("sum_") + k, 0.0) + n * v.value()[k].get<double>();
    }
  }
  for (auto v = pooled.begin(); v != pooled.end(); ++v) {
    json out = {{"episodes", v.value()["episodes"]}};
    const double n = v.value()["episodes"].get<double>();
    for (auto f = v.value().begin(); f != v.value().end(); ++f)
      if (f.key().rfind("sum_", 0) == 0) out[f.key().substr(4)] = n > 0 ? f.value().get<double>() / n : 0.0;
    v.value() = out;
  }
  return pooled;
}

static std::string fixed3(double v) {
  std::ostringstream o;
  o << std::fixed << std::setprecision(3) << v;
  return o.str();
}

std::string markdown_table(const json& metrics, bool with_imagination) {
  std::ostringstream md;
  md << "| dataset | variant | episodes | SR [95 % CI] | stopped | ATE (m) | RPE trans (m) | RPE rot | final distance (m) | s / trajectory |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n";
  for (auto it = metrics.begin(); it != metrics.end(); ++it) {
    if (it.key() == kOrderingsKey) continue;
    for (auto v = it.value().begin(); v != it.value().end(); ++v) {
      if (v.key() == "imagination") continue;
      const json& m = v.value();
      md << std::fixed << std::setprecision(3) << "| " << it.key() << " | " << v.key() << " | " << m["episodes"].get<int>() << " | "
         << m["sr"].get<double>() << (m.contains("sr_ci95") ? " [" + fixed3(m["sr_ci95"][0].get<double>()) + ", " + fixed3(m["sr_ci95"][1].get<double>()) + "]" : std::string())
         << " | " << m["stopped"].get<double>() << " | " << m["ate"].get<double>() << " | "
         << m["rpe_translation"].get<double>() << " | " << m["rpe_rotation"].get<double>() << " | " << m["final_distance"].get<double>()
         << " | " << m["seconds_per_trajectory"].get<double>() << " |\n";
    }
  }
  if (with_imagination)
    md << "\n| dataset | frames | SSIM 1-step | PSNR 1-step | SSIM @5 | PSNR @5 | tokenizer SSIM | tokenizer PSNR | SSIM, copying the current view | "
          "codes as real, 1-step | codes as real, copying the current view | distinct codes, 1-step / real |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (auto it = metrics.begin(); it != metrics.end(); ++it) {
    if (it.key() == kOrderingsKey || !it.value().contains("imagination")) continue;
    const json& im = it.value()["imagination"];
    md << std::fixed << std::setprecision(3) << "| " << it.key() << " | " << im["frames"].get<int>() << " | " << im["ssim_1"].get<double>()
       << " | " << im["psnr_1"].get<double>() << " | " << (im.contains("ssim_5") ? im["ssim_5"].get<double>() : 0.0) << " | "
       << (im.contains("psnr_5") ? im["psnr_5"].get<double>() : 0.0) << " | " << im["tokenizer_ssim"].get<double>() << " | "
       << im["tokenizer_psnr"].get<double>() << " | " << im.value("copy_current_ssim", 0.0) << " | " << im.value("code_agreement_1", 0.0) << " | "
       << im.value("copy_current_code_agreement", 0.0) << " | " << std::setprecision(1) << im.value("distinct_codes_1", 0.0) << " / "
       << im.value("distinct_codes_real", 0.0) << " |\n";
  }
  if (metrics.contains(kOrderingsKey)) md << "\n" << orderings_table(metrics[kOrderingsKey]);
  return md.str();
}

void plot_overlays(const fs::path& path, const std::vector<EpisodeRecord>& records, const std::string& title) {
  const int cell = 220, cols = 3;
  const int n = std::min<int>(static_cast<int>(records.size()), 6);
  if (n == 0) return;
  const int rows = (n + cols - 1) / cols;
  cv::Mat img(rows * cell + 24, cols * cell, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(img, title + "  (green: ground truth, red: predicted)", {6, 17}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
  for (int i = 0; i < n; ++i) {
    const auto& gt = records[i].ground_truth;
    const auto& pred = records[i].predicted;
    double minx = 1e9, maxx = -1e9, miny = 1e9, maxy = -1e9;
    for (const auto* v : {&gt, &pred})
      for (const auto& p : *v) minx = std::min(minx, p.x), maxx = std::max(maxx, p.x), miny = std::min(miny, p.y), maxy = std::max(maxy, p.y);
    const double span = std::max({maxx - minx, maxy - miny, 1e-6});
    const int ox = (i % cols) * cell, oy = 24 + (i / cols) * cell;
    auto px = [&](const dataset::Pose2& p) {
      return cv::Point(ox + 15 + static_cast<int>((p.x - minx) / span * (cell - 30)),
                       oy + cell - 15 - static_cast<int>((p.y - miny) / span * (cell - 30)));
    };
    for (const auto& [v, col] : {std::pair{&gt, cv::Scalar(40, 160, 40)}, std::pair{&pred, cv::Scalar(40, 40, 210)}}) {
      for (std::size_t k = 0; k + 1 < v->size(); ++k) cv::line(img, px((*v)[k]), px((*v)[k + 1]), col, 2, cv::LINE_AA);
      for (const auto& p : *v) cv::circle(img, px(p), 3, col, -1, cv::LINE_AA);
    }
    cv::rectangle(img, {ox + 2, oy + 2}, {ox + cell - 2, oy + cell - 2}, {200, 200, 200});
  }
  cv::imwrite(path.string(), img);
}

std::string file_safe(const std::string& variant) {
  std::string safe = variant;
  std::replace(safe.begin(), safe.end(), '/', '_');
  std::replace(safe.begin(), safe.end(), '+', '_');
  return safe;
}

std::string overlay_file_name(const std::string& dataset, const std::string& variant) {
  return "trajectories_" + dataset + "_" + file_safe(variant) + ".png";
}

void write_report(const fs::path& out, const json& metrics, const json& settings, bool with_imagination) {
  worldmodel::write_json_file(out / "metrics.json", metrics);
  worldmodel::write_json_file(out / "settings.json", settings);
  const std::string table = markdown_table(metrics, with_imagination);
  worldmodel::write_file_atomically(out / "table.md", [&](std::ostream& o) { o << table; });
}

}  // namespace uniwm::planner
