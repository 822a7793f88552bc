#include "sim/navigation.h"

#include <algorithm>
#include <cmath>
#include <queue>

#include "dataset/preprocess.h"
#include "worldmodel/error.h"

namespace uniwm::sim {

using dataset::wrap_angle;

std::optional<std::vector<Point>> plan_path(const World& w, Point start, Point goal, double radius) {
  const double cs = w.cell_size();
  const int W = w.width(), H = w.height();
  auto cell_of = [&](Point p) { return std::pair{static_cast<int>(std::floor(p.x / cs)), static_cast<int>(std::floor(p.y / cs))}; };
  auto usable = [&](int x, int y) { return x >= 0 && y >= 0 && x < W && y < H && w.disc_free((x + 0.5) * cs, (y + 0.5) * cs, radius); };
  const auto [sx, sy] = cell_of(start);
  const auto [gx, gy] = cell_of(goal);
  if (!usable(sx, sy) || !usable(gx, gy)) return std::nullopt;
  std::vector<double> g(static_cast<std::size_t>(W) * H, 1e30);
  std::vector<int> parent(g.size(), -1);
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> open;
  auto idx = [&](int x, int y) { return y * W + x; };
  auto h = [gx = gx, gy = gy](int x, int y) { return std::hypot(x - gx, y - gy); };  // clang 14 cannot capture a structured binding
  g[idx(sx, sy)] = 0;
  open.push({h(sx, sy), idx(sx, sy)});
  while (!open.empty()) {
    const auto [f, cur] = open.top();
    open.pop();
    const int cx = cur % W, cy = cur / W;
    if (cx == gx && cy == gy) break;
    if (f - h(cx, cy) > g[cur] + 1e-9) continue;  // stale
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        if (!dx && !dy) continue;
        const int nx = cx + dx, ny = cy + dy;
        if (!usable(nx, ny)) continue;
        if (dx && dy && (!usable(cx + dx, cy) || !usable(cx, cy + dy))) continue;  // no corner cutting
        const double ng = g[cur] + ((dx && dy) ? M_SQRT2 : 1.0);
        if (ng < g[idx(nx, ny)]) {
          g[idx(nx, ny)] = ng;
          parent[idx(nx, ny)] = cur;
          open.push({ng + h(nx, ny), idx(nx, ny)});
        }
      }
  }
  if (parent[idx(gx, gy)] < 0 && !(sx == gx && sy == gy)) return std::nullopt;
  std::vector<Point> path;
  for (int c = idx(gx, gy); c >= 0; c = parent[c]) path.push_back({(c % W + 0.5) * cs, (c / W + 0.5) * cs});
  std::reverse(path.begin(), path.end());
  path.front() = start;
  path.back() = goal;
  return path;
}

std::vector<Point> smooth_path(const World& w, const std::vector<Point>& path, double radius) {
  if (path.size() < 3) return path;
  std::vector<Point> out{path.front()};
  std::size_t i = 0;
  while (i + 1 < path.size()) {
    std::size_t j = path.size() - 1;
    while (j > i + 1 && !w.segment_free(path[i].x, path[i].y, path[j].x, path[j].y, radius)) --j;
    out.push_back(path[j]);
    i = j;
  }
  return out;
}

namespace {

// Path lengths (metres, 8-connected grid steps) from one cell to every usable cell.
std::vector<double> geodesic_from(const World& w, int sx, int sy, double radius) {
  const int W = w.width(), H = w.height();
  const double cs = w.cell_size();
  std::vector<char> usable(static_cast<std::size_t>(W) * H);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) usable[y * W + x] = w.disc_free((x + 0.5) * cs, (y + 0.5) * cs, radius);
  std::vector<double> dist(usable.size(), 1e30);
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> open;
  dist[sy * W + sx] = 0;
  open.push({0, sy * W + sx});
  while (!open.empty()) {
    const auto [d, cur] = open.top();
    open.pop();
    if (d > dist[cur]) continue;
    const int cx = cur % W, cy = cur / W;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int nx = cx + dx, ny = cy + dy;
        if ((!dx && !dy) || nx < 0 || ny < 0 || nx >= W || ny >= H || !usable[ny * W + nx]) continue;
        if (dx && dy && (!usable[cy * W + nx] || !usable[ny * W + cx])) continue;
        const double nd = d + ((dx && dy) ? M_SQRT2 : 1.0) * cs;
        if (nd < dist[ny * W + nx]) {
          dist[ny * W + nx] = nd;
          open.push({nd, ny * W + nx});
        }
      }
  }
  return dist;
}

}  // namespace

std::optional<std::vector<CameraPose>> sample_trajectory(const World& w, std::mt19937_64& rng, const TrajectoryConfig& c,
                                                         int attempts) {
  std::uniform_real_distribution<double> ux(0.0, w.width() * w.cell_size()), uy(0.0, w.height() * w.cell_size());
  std::uniform_real_distribution<double> jitter(-0.25, 0.25);
  std::normal_distribution<double> pos_noise(0.0, c.position_noise), yaw_noise(0.0, c.heading_noise);
  const double cs = w.cell_size();
  for (int a = 0; a < attempts; ++a) {
    const Point s{ux(rng), uy(rng)};
    if (!w.disc_free(s.x, s.y, c.radius)) continue;
    // The goal: a free cell whose path length from the start gives min..max steps.
    const int sx = static_cast<int>(std::floor(s.x / cs)), sy = static_cast<int>(std::floor(s.y / cs));
    if (!w.disc_free((sx + 0.5) * cs, (sy + 0.5) * cs, c.radius)) continue;
    const auto dist = geodesic_from(w, sx, sy, c.radius);
    std::vector<int> candidates;
    for (int i = 0; i < static_cast<int>(dist.size()); ++i)
      if (dist[i] >= (c.min_steps + 1) * c.step_length && dist[i] <= (c.max_steps - 1) * c.step_length) candidates.push_back(i);
    if (candidates.empty()) continue;
    const int gi = candidates[std::uniform_int_distribution<std::size_t>(0, candidates.size() - 1)(rng)];
    Point g{(gi % w.width() + 0.5) * cs + jitter(rng) * cs, (gi / w.width() + 0.5) * cs + jitter(rng) * cs};
    if (!w.disc_free(g.x, g.y, c.radius)) g = {(gi % w.width() + 0.5) * cs, (gi / w.width() + 0.5) * cs};
    auto raw = plan_path(w, s, g, c.radius);
    if (!raw) continue;
    const auto path = smooth_path(w, *raw, c.radius);
    // Arc length along the polyline.
    std::vector<double> acc{0.0};
    for (std::size_t i = 1; i < path.size(); ++i) acc.push_back(acc.back() + std::hypot(path[i].x - path[i - 1].x, path[i].y - path[i - 1].y));
    const int n = static_cast<int>(std::floor(acc.back() / c.step_length));
    if (n < c.min_steps || n > c.max_steps) continue;
    std::vector<Point> pts;
    std::size_t seg = 0;
    for (int k = 0; k <= n; ++k) {
      const double s_k = k * c.step_length;
      while (seg + 2 < path.size() && acc[seg + 1] < s_k) ++seg;
      const double len = acc[seg + 1] - acc[seg];
      const double t = len > 0 ? std::clamp((s_k - acc[seg]) / len, 0.0, 1.0) : 0.0;
      Point p{path[seg].x + t * (path[seg + 1].x - path[seg].x), path[seg].y + t * (path[seg + 1].y - path[seg].y)};
      if (k > 0) {
        p.x += pos_noise(rng);
        p.y += pos_noise(rng);
      }
      pts.push_back(p);
    }
    bool ok = true;
    for (int k = 0; k < n && ok; ++k) ok = w.segment_free(pts[k].x, pts[k].y, pts[k + 1].x, pts[k + 1].y, c.radius);
    if (!ok) continue;
    std::vector<CameraPose> poses;
    for (int k = 0; k <= n; ++k) {
      const int j = std::min(k, n - 1);
      const double heading = std::atan2(pts[j + 1].y - pts[j].y, pts[j + 1].x - pts[j].x);
      poses.push_back({pts[k].x, pts[k].y, wrap_angle(heading + yaw_noise(rng))});
    }
    return poses;
  }
  return std::nullopt;
}

Simulator::Simulator(const World& world, RenderConfig render, double radius)
    : world_(world), renderer_(world, render), radius_(radius) {}

StepResult Simulator::step(const Eigen::Vector3d& a) {
  if (!a.allFinite()) throw Error("simulator: action holds NaN or Inf");
  const double c = std::cos(pose_.yaw), s = std::sin(pose_.yaw);
  const double tx = pose_.x + c * a[0] - s * a[1], ty = pose_.y + s * a[0] + c * a[1];
  StepResult r;
  if (world_.segment_free(pose_.x, pose_.y, tx, ty, radius_)) {
    pose_ = {tx, ty, wrap_angle(pose_.yaw + a[2])};
    r.pose = pose_;
    return r;
  }
  // Stop at the last free point along the segment (bisection on the fraction travelled).
  double lo = 0.0, hi = 1.0;
  for (int it = 0; it < 30; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (world_.segment_free(pose_.x, pose_.y, pose_.x + mid * (tx - pose_.x), pose_.y + mid * (ty - pose_.y), radius_)) lo = mid;
    else hi = mid;
  }
  pose_ = {pose_.x + lo * (tx - pose_.x), pose_.y + lo * (ty - pose_.y), wrap_angle(pose_.yaw + a[2])};
  r.pose = pose_;
  r.collided = true;
  return r;
}

}  // namespace uniwm::sim
