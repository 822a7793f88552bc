#include "sim/driving.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <utility>

#include "dataset/preprocess.h"
#include "worldmodel/error.h"

namespace uniwm::sim {

namespace {

using dataset::wrap_angle;

using Cell = std::pair<int, int>;
Cell cell_of(const World& w, double x, double y) {
  return {static_cast<int>(std::floor(x / w.cell_size())), static_cast<int>(std::floor(y / w.cell_size()))};
}

// The direction with the most free space around a start, as an operator starting a recording faces.
double most_open_heading(const World& w, double x, double y, double radius, double lookahead, double* run) {
  double heading = 0;
  *run = -1;
  for (int k = 0; k < 36; ++k) {
    const double h = -M_PI + k * M_PI / 18;
    const double r = free_run(w, x, y, h, radius, lookahead);
    if (r > *run) *run = r, heading = h;
  }
  return heading;
}

struct Turn {
  double angle = 0;
  double score = -std::numeric_limits<double>::infinity();
};

}  // namespace

double free_run(const World& w, double x, double y, double heading, double radius, double limit) {
  const double step = std::max(0.05, radius / 2);
  const double dx = std::cos(heading), dy = std::sin(heading);
  double d = 0;
  while (d + step <= limit) {
    if (!w.disc_free(x + (d + step) * dx, y + (d + step) * dy, radius)) return d;
    d += step;
  }
  return limit;
}

std::optional<std::vector<CameraPose>> drive_trajectory(const World& w, std::mt19937_64& rng, const DrivingConfig& c, int attempts) {
  if (c.min_steps < 1 || c.max_steps < c.min_steps) throw UsageError("driving: min_steps must be at least 1 and at most max_steps");
  if (!(c.step_length > 0) || !(c.max_turn > 0) || !(c.lookahead >= c.step_length))
    throw UsageError("driving: step_length and max_turn must be positive, lookahead at least step_length");
  const double extent_x = w.width() * w.cell_size(), extent_y = w.height() * w.cell_size();
  std::uniform_real_distribution<double> ux(0.0, extent_x), uy(0.0, extent_y);
  std::normal_distribution<double> pos_noise(0.0, c.position_noise), yaw_noise(0.0, c.heading_noise), drift(0.0, c.preference_noise);
  constexpr int kFan = 13;  // candidate turns, evenly from -max_turn to +max_turn
  for (int a = 0; a < attempts; ++a) {
    double x = ux(rng), y = uy(rng);
    if (!w.disc_free(x, y, 2 * c.radius)) continue;
    double open = 0;
    double heading = most_open_heading(w, x, y, c.radius, c.lookahead, &open);
    if (open < 2 * c.step_length) continue;
    std::vector<CameraPose> poses{{x, y, wrap_angle(heading + yaw_noise(rng))}};
    std::set<Cell> driven{cell_of(w, x, y)};
    double last_turn = 0, preference = 0;
    while (static_cast<int>(poses.size()) - 1 < c.max_steps) {
      // The operator's preference drifts slowly: it decides which branch a junction takes.
      preference = std::clamp(0.9 * preference + drift(rng), -c.max_turn, c.max_turn);
      Turn best;
      for (int k = 0; k < kFan; ++k) {
        const double t = -c.max_turn + 2 * c.max_turn * k / (kFan - 1);
        const double h = heading + t;
        const double run = free_run(w, x, y, h, c.radius, c.lookahead);
        if (run < 1.5 * c.step_length) continue;
        const double probe = std::min(run, 2 * c.step_length);
        const bool again = driven.count(cell_of(w, x + probe * std::cos(h), y + probe * std::sin(h))) > 0;
        const double score = run - c.turn_cost * std::abs(t - preference) - c.smoothness_cost * std::abs(t - last_turn) -
                             (again ? c.revisit_cost : 0.0);
        if (score > best.score) best = {t, score};
      }
      if (!std::isfinite(best.score)) break;  // a dead end: the recording stops here
      // A step of constant curvature: the chord runs at half the turn, the new heading at all of it.
      const double chord = heading + best.angle / 2;
      const double nx = x + c.step_length * std::cos(chord) + pos_noise(rng), ny = y + c.step_length * std::sin(chord) + pos_noise(rng);
      if (!w.segment_free(x, y, nx, ny, c.radius)) break;
      x = nx, y = ny;
      heading = wrap_angle(heading + best.angle);
      last_turn = best.angle;
      driven.insert(cell_of(w, x, y));
      poses.push_back({x, y, wrap_angle(heading + yaw_noise(rng))});
    }
    if (static_cast<int>(poses.size()) - 1 >= c.min_steps) return poses;
  }
  return std::nullopt;
}

}  // namespace uniwm::sim
