#include "planner/episode_map.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

namespace uniwm::planner {

namespace {

const cv::Scalar kWall{70, 70, 70}, kFree{250, 250, 250}, kTruth{40, 160, 40}, kPredicted{40, 40, 210}, kGoal{200, 120, 0},
    kCollision{0, 140, 255}, kText{20, 20, 20};

// The area shown, in metres: every pose of both paths and the goal, plus the margin.
struct Area {
  double x0, y0, x1, y1;
};
Area area_of(const EpisodeRecord& r, double margin) {
  Area a{1e18, 1e18, -1e18, -1e18};
  auto add = [&](const dataset::Pose2& p) {
    a.x0 = std::min(a.x0, p.x), a.y0 = std::min(a.y0, p.y), a.x1 = std::max(a.x1, p.x), a.y1 = std::max(a.y1, p.y);
  };
  add(r.start);
  if (r.goal) add(*r.goal);
  for (const auto& p : r.ground_truth) add(p);
  for (const auto& p : r.predicted) add(p);
  return {a.x0 - margin, a.y0 - margin, a.x1 + margin, a.y1 + margin};
}

// The image with lines of text above it, widened to fit the longest line.
cv::Mat with_legend(const cv::Mat& img, const std::vector<std::string>& lines) {
  constexpr double kScale = 0.45;
  constexpr int kLine = 18;
  int width = img.cols;
  for (const auto& l : lines) width = std::max(width, cv::getTextSize(l, cv::FONT_HERSHEY_SIMPLEX, kScale, 1, nullptr).width + 8);
  cv::Mat out(img.rows + kLine * static_cast<int>(lines.size()) + 4, width, CV_8UC3, cv::Scalar(255, 255, 255));
  for (std::size_t i = 0; i < lines.size(); ++i)
    cv::putText(out, lines[i], {4, 14 + kLine * static_cast<int>(i)}, cv::FONT_HERSHEY_SIMPLEX, kScale, kText, 1, cv::LINE_AA);
  img.copyTo(out(cv::Rect(0, out.rows - img.rows, img.cols, img.rows)));
  return out;
}

}  // namespace

cv::Mat draw_episode_map(const sim::World& world, const EpisodeRecord& r, const EpisodeMapStyle& s) {
  Area a = area_of(r, s.margin_m);
  // At least min_side pixels a side: widen the area around its centre.
  const double min_m = static_cast<double>(s.min_side) / s.pixels_per_metre;
  for (auto [lo, hi] : {std::pair{&a.x0, &a.x1}, std::pair{&a.y0, &a.y1}})
    if (*hi - *lo < min_m) {
      const double c = (*lo + *hi) / 2;
      *lo = c - min_m / 2, *hi = c + min_m / 2;
    }
  const double ppm = s.pixels_per_metre;
  const int w = static_cast<int>(std::ceil((a.x1 - a.x0) * ppm)), h = static_cast<int>(std::ceil((a.y1 - a.y0) * ppm));
  cv::Mat img(h, w, CV_8UC3, kFree);
  // World y grows upwards, image rows downwards.
  auto px = [&](double x, double y) { return cv::Point(static_cast<int>((x - a.x0) * ppm), static_cast<int>((a.y1 - y) * ppm)); };
  const double cs = world.cell_size();
  for (int cy = static_cast<int>(std::floor(a.y0 / cs)); cy <= static_cast<int>(std::floor(a.y1 / cs)); ++cy)
    for (int cx = static_cast<int>(std::floor(a.x0 / cs)); cx <= static_cast<int>(std::floor(a.x1 / cs)); ++cx)
      if (world.blocked(cx, cy)) cv::rectangle(img, px(cx * cs, (cy + 1) * cs), px((cx + 1) * cs, cy * cs), kWall, cv::FILLED);

  const int radius_px = std::max(3, static_cast<int>(r.step_length * ppm));
  if (r.goal) {
    cv::circle(img, px(r.goal->x, r.goal->y), radius_px, kGoal, 1, cv::LINE_AA);  // the success radius
    cv::drawMarker(img, px(r.goal->x, r.goal->y), kGoal, cv::MARKER_STAR, 14, 2, cv::LINE_AA);
  }
  auto path = [&](const std::vector<dataset::Pose2>& poses, const cv::Scalar& colour) {
    for (std::size_t k = 0; k + 1 < poses.size(); ++k)
      cv::line(img, px(poses[k].x, poses[k].y), px(poses[k + 1].x, poses[k + 1].y), colour, 2, cv::LINE_AA);
    for (const auto& p : poses) {
      cv::circle(img, px(p.x, p.y), 3, colour, cv::FILLED, cv::LINE_AA);
      // Heading: a short tick in the direction the robot faces.
      cv::line(img, px(p.x, p.y), px(p.x + 0.25 * std::cos(p.yaw), p.y + 0.25 * std::sin(p.yaw)), colour, 1, cv::LINE_AA);
    }
  };
  path(r.ground_truth, kTruth);
  path(r.predicted, kPredicted);
  cv::circle(img, px(r.start.x, r.start.y), 6, kText, 2, cv::LINE_AA);
  for (int k : r.collision_steps)
    if (k >= 0 && k < static_cast<int>(r.predicted.size()))
      cv::drawMarker(img, px(r.predicted[k].x, r.predicted[k].y), kCollision, cv::MARKER_TILTED_CROSS, 12, 2, cv::LINE_AA);
  if (r.stopped && !r.predicted.empty())
    cv::drawMarker(img, px(r.predicted.back().x, r.predicted.back().y), kPredicted, cv::MARKER_SQUARE, 12, 2, cv::LINE_AA);

  const std::string verdict = std::string(r.success ? "reached" : "missed") + (r.stopped ? ", stopped" : ", did not stop") + ", " +
                              std::to_string(r.steps.size()) + " steps, " + cv::format("%.2f m from the goal", r.final_distance) +
                              (r.collisions ? cv::format(", %d collisions", r.collisions) : std::string());
  return with_legend(img, {r.trajectory + (r.first_frame ? cv::format(" from frame %d", r.first_frame) : std::string()) + " (" + r.variant + ")",
                           verdict});
}

cv::Mat draw_episode_sheet(const sim::World& world, const sim::RenderConfig& camera, const EpisodeRecord& r,
                           const worldmodel::ImageTokenizer& images, const EpisodeMapStyle& style) {
  const sim::Renderer renderer(world, camera);
  std::vector<cv::Mat> seen, imagined;
  for (std::size_t k = 0; k < r.steps.size(); ++k) {
    cv::Mat view;
    if (k + 1 < r.predicted.size()) renderer.render({r.predicted[k + 1].x, r.predicted[k + 1].y, r.predicted[k + 1].yaw}, view);
    seen.push_back(view);
    imagined.push_back(r.steps[k].imagined.empty() ? cv::Mat() : images.decode(r.steps[k].imagined));
  }
  cv::Mat goal;
  if (r.goal) renderer.render({r.goal->x, r.goal->y, r.goal->yaw}, goal);
  const cv::Mat strip = view_strip({{"goal", {goal}}, {"seen", seen}, {"imagined", imagined}}, 96);
  const cv::Mat map = draw_episode_map(world, r, style);
  const int width = std::max(map.cols, strip.cols);
  auto padded = [&](const cv::Mat& m) {
    cv::Mat out;
    cv::copyMakeBorder(m, out, 0, 0, 0, width - m.cols, cv::BORDER_CONSTANT, cv::Scalar(255, 255, 255));
    return out;
  };
  cv::Mat sheet;
  cv::vconcat(std::vector<cv::Mat>{padded(map), padded(strip)}, sheet);
  return sheet;
}

cv::Mat view_strip(const std::vector<std::pair<std::string, std::vector<cv::Mat>>>& rows, int side) {
  constexpr int label = 96, gap = 4;
  std::size_t cols = 0;
  for (const auto& [name, views] : rows) cols = std::max(cols, views.size());
  cv::Mat img(static_cast<int>(rows.size()) * (side + gap) + gap, label + static_cast<int>(cols) * (side + gap) + gap, CV_8UC3,
              cv::Scalar(255, 255, 255));
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const int y = gap + static_cast<int>(r) * (side + gap);
    cv::putText(img, rows[r].first, {4, y + side / 2}, cv::FONT_HERSHEY_SIMPLEX, 0.45, kText, 1, cv::LINE_AA);
    for (std::size_t c = 0; c < cols; ++c) {
      const cv::Rect cell(label + gap + static_cast<int>(c) * (side + gap), y, side, side);
      const bool have = c < rows[r].second.size() && !rows[r].second[c].empty();
      if (!have) {
        img(cell).setTo(cv::Scalar(200, 200, 200));
        continue;
      }
      cv::Mat v = rows[r].second[c];
      if (v.channels() == 1) cv::cvtColor(v, v, cv::COLOR_GRAY2BGR);
      // Nearest neighbour: a 64-pixel view enlarged stays sharp instead of blurred.
      cv::resize(v, img(cell), cell.size(), 0, 0, cv::INTER_NEAREST);
    }
  }
  return img;
}

}  // namespace uniwm::planner
