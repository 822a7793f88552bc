#include "planner/token_probe.h"

#include <cmath>
#include <opencv2/core.hpp>

#include "planner/goal_views.h"
#include "worldmodel/error.h"

namespace uniwm::planner {

int codes_changed(std::span<const int> a, std::span<const int> b) {
  if (a.size() != b.size())
    throw Error("token probe: views with " + std::to_string(a.size()) + " and " + std::to_string(b.size()) + " image codes");
  int n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) n += a[i] != b[i];
  return n;
}

nlohmann::json ViewDistance::to_json() const {
  return {{"views", views}, {"codes_changed", codes}, {"pixel_rmse", pixels}, {"closer_than_one_step_before", {{"codes", codes_closer}, {"pixels", pixels_closer}}}};
}

nlohmann::json TokenProbe::to_json() const {
  return {{"tasks", tasks},
          {"codes_per_view", codes_per_view},
          {"one_step_before", before.to_json()},
          {"mid_path", mid.to_json()},
          {"near_goal", near.to_json()},
          {"near_goal_shift_only", shifted.to_json()},
          {"near_goal_turn_only", turned.to_json()},
          {"goal_rendered_anew", rendered_goal.to_json()}};
}

namespace {
double pixel_rmse(const worldmodel::ImageTokenizer& t, const cv::Mat& a, const cv::Mat& b) {
  cv::Mat fa, fb;
  t.preprocess(a).convertTo(fa, CV_64F);
  t.preprocess(b).convertTo(fb, CV_64F);
  return std::sqrt(cv::norm(fa, fb, cv::NORM_L2SQR) / static_cast<double>(fa.total() * fa.channels()));
}
double closer(double a, double b) { return a < b ? 1.0 : a == b ? 0.5 : 0.0; }

struct Measured {
  int codes;
  double pixels;
};

void add(ViewDistance& d, const Measured& m, const Measured& before) {
  d.codes += m.codes;
  d.pixels += m.pixels;
  d.codes_closer += closer(m.codes, before.codes);
  d.pixels_closer += closer(m.pixels, before.pixels);
  ++d.views;
}

void average(ViewDistance& d) {
  if (d.views == 0) return;
  d.codes /= d.views;
  d.pixels /= d.views;
  d.codes_closer /= d.views;
  d.pixels_closer /= d.views;
}
}  // namespace

TokenProbe probe_tokens(const worldmodel::ImageTokenizer& tok, const ProbeConfig& c) {
  const std::vector<dataset::Episode> eps = probe_tasks(c, "token probe");
  SimViews sim(c.data);
  TokenProbe r;
  r.codes_per_view = tok.tokens_per_image();
  for (const auto& e : eps) {
    const GoalViews v = goal_views(sim, e);
    const std::vector<int> goal = tok.encode(v.goal);
    auto measure = [&](const cv::Mat& view) { return Measured{codes_changed(tok.encode(view), goal), pixel_rmse(tok, view, v.goal)}; };
    const Measured before = measure(v.before);
    add(r.before, before, before);
    add(r.mid, measure(v.mid), before);
    for (auto [view, into] : {std::pair{&v.near, &r.near}, {&v.near_shifted, &r.shifted}, {&v.near_turned, &r.turned}, {&v.rendered_goal, &r.rendered_goal}})
      if (*view) add(*into, measure(**view), before);
    ++r.tasks;
  }
  for (ViewDistance* d : {&r.before, &r.mid, &r.near, &r.shifted, &r.turned, &r.rendered_goal}) average(*d);
  return r;
}

}  // namespace uniwm::planner
