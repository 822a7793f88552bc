#include "dataset/preprocess.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <map>
#include <numbers>

#include "worldmodel/error.h"
#include "worldmodel/json_file.h"

namespace uniwm::dataset {

double wrap_angle(double a) {
  a = std::fmod(a, 2.0 * std::numbers::pi);
  if (a <= -std::numbers::pi) a += 2.0 * std::numbers::pi;
  if (a > std::numbers::pi) a -= 2.0 * std::numbers::pi;
  return a;
}

Eigen::Vector3d relative_action(const Pose2& from, const Pose2& to) {
  const double c = std::cos(from.yaw), s = std::sin(from.yaw);
  const double wx = to.x - from.x, wy = to.y - from.y;
  return {c * wx + s * wy, -s * wx + c * wy, wrap_angle(to.yaw - from.yaw)};
}

Pose2 apply_action(const Pose2& p, const Eigen::Vector3d& a) {
  const double c = std::cos(p.yaw), s = std::sin(p.yaw);
  return {p.x + c * a[0] - s * a[1], p.y + s * a[0] + c * a[1], wrap_angle(p.yaw + a[2])};
}

double published_step_length(const std::string& dataset) {
  static const std::map<std::string, double> spacing = {
      {"go_stanford", 0.12}, {"recon", 0.25}, {"scand", 0.38}, {"sacson", 0.255}, {"huron", 0.255}, {"tartan_drive", 0.72}};
  auto it = spacing.find(dataset);
  return it == spacing.end() ? 0.0 : it->second;
}

double recorded_step_length(const std::filesystem::path& dataset_dir) {
  const auto meta = dataset_dir / "dataset.json";
  if (!std::filesystem::exists(meta)) return 0.0;
  const auto j = worldmodel::read_json_file(meta, "dataset description");
  if (j.contains("step_length") && !j["step_length"].is_number())
    throw Error(meta.string() + ": field 'step_length' is not a number");
  return j.value("step_length", 0.0);
}

double measured_step_length(const std::vector<Trajectory>& trajectories) {
  double sum = 0.0;
  long n = 0;
  for (const auto& t : trajectories)
    for (int i = 0; i + 1 < t.length(); ++i) {
      sum += (t.position.row(i + 1) - t.position.row(i)).norm();
      ++n;
    }
  return n ? sum / n : 0.0;
}

std::vector<Episode> preprocess(const Trajectory& t, const std::string& dataset, double step_length,
                                const PreprocessOptions& options) {
  if (!(step_length > 0)) throw Error("trajectory " + t.name + ": step length must be positive");
  std::vector<Episode> out;
  auto pose_at = [&](int i) { return Pose2{t.position(i, 0), t.position(i, 1), wrap_angle(t.yaw[i])}; };
  int begin = 0;
  auto flush = [&](int end) {  // poses [begin, end]
    if (end - begin < options.min_steps) return;
    Episode e;
    e.dataset = dataset;
    e.trajectory = t.name;
    e.first_frame = begin;
    e.step_length = step_length;
    for (int i = begin; i <= end; ++i) {
      Pose2 p = pose_at(i);
      e.poses.push_back({p.x / step_length, p.y / step_length, p.yaw});
      e.frames.push_back(t.frame_files[i]);
    }
    for (std::size_t i = 0; i + 1 < e.poses.size(); ++i) e.actions.push_back(relative_action(e.poses[i], e.poses[i + 1]));
    out.push_back(std::move(e));
  };
  for (int i = 0; i + 1 < t.length(); ++i) {
    const double dx = relative_action(pose_at(i), pose_at(i + 1))[0];
    if (dx < -options.backward_tolerance) {  // step i -> i+1 goes backward: cut before it
      flush(i);
      begin = i + 1;
    }
  }
  flush(t.length() - 1);
  return out;
}

std::vector<Episode> tasks_of(const Episode& e, int task_steps, int min_steps) {
  if (task_steps < 1) throw UsageError("tasks: task_steps must be at least 1");
  std::vector<Episode> out;
  for (int begin = 0; begin < e.steps(); begin += task_steps) {
    const int end = std::min(e.steps(), begin + task_steps);  // poses [begin, end]
    if (end - begin < min_steps) break;
    Episode t;
    t.dataset = e.dataset;
    t.trajectory = e.trajectory;
    t.first_frame = e.first_frame + begin;
    t.step_length = e.step_length;
    t.poses.assign(e.poses.begin() + begin, e.poses.begin() + end + 1);
    t.frames.assign(e.frames.begin() + begin, e.frames.begin() + end + 1);
    t.actions.assign(e.actions.begin() + begin, e.actions.begin() + end);
    out.push_back(std::move(t));
  }
  return out;
}

std::vector<Episode> load_episodes(const std::filesystem::path& dataset_dir, const PreprocessOptions& options) {
  const std::string dataset = dataset_dir.filename().string();
  std::vector<Trajectory> trajectories;
  for (const auto& dir : list_trajectories(dataset_dir)) trajectories.push_back(load_trajectory(dir));
  if (trajectories.empty()) throw Error(dataset_dir.string() + ": no trajectory (no sub-folder with traj_data.pkl)");
  double spacing = options.step_length;
  if (!(spacing > 0)) spacing = recorded_step_length(dataset_dir);
  if (!(spacing > 0)) spacing = published_step_length(dataset);
  if (!(spacing > 0)) spacing = measured_step_length(trajectories);
  if (!(spacing > 0)) throw Error(dataset_dir.string() + ": cannot determine the step length (no motion)");
  std::vector<Episode> out;
  for (const auto& t : trajectories) {
    auto eps = preprocess(t, dataset, spacing, options);
    out.insert(out.end(), std::make_move_iterator(eps.begin()), std::make_move_iterator(eps.end()));
  }
  return out;
}

bool in_test_split(const std::string& trajectory, double test_fraction, std::uint64_t seed) {
  // FNV-1a of the name mixed with the seed, then splitmix64: stable across platforms.
  std::uint64_t h = 1469598103934665603ull ^ seed;
  for (unsigned char c : trajectory) h = (h ^ c) * 1099511628211ull;
  h += 0x9E3779B97F4A7C15ull;
  h = (h ^ (h >> 30)) * 0xBF58476D1CE4E5B9ull;
  h = (h ^ (h >> 27)) * 0x94D049BB133111EBull;
  h ^= h >> 31;
  return static_cast<double>(h >> 11) / 9007199254740992.0 < test_fraction;
}

namespace {

void check_segment(const Episode& e, int start, int goal) {
  const int n = static_cast<int>(e.poses.size());
  if (start < 0 || goal <= start || goal >= n)
    throw Error("trajectory " + e.trajectory + ": segment " + std::to_string(start) + ".." + std::to_string(goal) +
                " is not inside its " + std::to_string(n) + " poses");
}

}  // namespace

std::vector<PlannerSample> planner_samples(const Episode& e, int start, int goal) {
  check_segment(e, start, goal);
  std::vector<PlannerSample> out;
  for (int t = start; t <= goal; ++t) {
    PlannerSample s;
    s.episode = &e;
    s.start = start;
    s.goal = goal;
    s.current = t;
    s.stop = t == goal;
    if (!s.stop) s.action = e.actions[t];
    out.push_back(s);
  }
  return out;
}

std::vector<WorldModelSample> world_model_samples(const Episode& e, int start, int goal) {
  check_segment(e, start, goal);
  std::vector<WorldModelSample> out;
  for (int t = start; t < goal; ++t) out.push_back({&e, start, goal, t, t + 1, e.actions[t]});
  return out;
}

std::vector<PlannerSample> planner_samples(const Episode& e) {
  return planner_samples(e, 0, static_cast<int>(e.poses.size()) - 1);
}

std::vector<WorldModelSample> world_model_samples(const Episode& e) {
  return world_model_samples(e, 0, static_cast<int>(e.poses.size()) - 1);
}

std::vector<std::pair<int, int>> sub_segments(const Episode& e) {
  const int last = static_cast<int>(e.poses.size()) - 1;
  std::vector<std::pair<int, int>> out;
  for (int a = 0; a < last; ++a)
    for (int b = a + 1; b <= last; ++b)
      if (a != 0 || b != last) out.emplace_back(a, b);
  return out;
}

}  // namespace uniwm::dataset
