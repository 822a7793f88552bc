#include "planner/episode_runner.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "planner/sim_views.h"
#include "sim/navigation.h"
#include "worldmodel/error.h"

namespace uniwm::planner {

using json = nlohmann::json;

namespace {

json pose_list(const std::vector<dataset::Pose2>& poses) {
  json a = json::array();
  for (const auto& p : poses) a.push_back({p.x, p.y, p.yaw});
  return a;
}

std::vector<dataset::Pose2> in_metres(std::vector<dataset::Pose2> poses, double scale) {
  for (auto& p : poses) p.x *= scale, p.y *= scale;
  return poses;
}

// The closed loop: the simulator executes each action and renders the real next view.
struct SimulatedRobot {
  sim::World world;
  sim::Simulator simulator;
  double scale;
  int collisions = 0;
  std::vector<int> collision_steps;  // 1-based: the pose reached by that step
  int executed = 0;
  SimulatedRobot(const sim::GenerateConfig& g, const dataset::Episode& e)
      : world(sim::world_for(g, trajectory_index(e.trajectory))), simulator(world, g.render), scale(e.step_length) {
    simulator.reset({e.poses.front().x * scale, e.poses.front().y * scale, e.poses.front().yaw});
  }
  std::vector<int> execute(const Eigen::Vector3d& a, const worldmodel::ImageTokenizer& images) {
    ++executed;
    if (simulator.step({a[0] * scale, a[1] * scale, a[2]}).collided) ++collisions, collision_steps.push_back(executed);
    cv::Mat rgb;
    simulator.observe(rgb);
    return images.encode(rgb);
  }
  dataset::Pose2 pose() const { return {simulator.pose().x / scale, simulator.pose().y / scale, simulator.pose().yaw}; }
};

void score(EpisodeRecord& r) {
  r.success = success(r.predicted.back(), r.ground_truth.back(), r.step_length);
  r.rpe = rpe(r.predicted, r.ground_truth);
  r.ate = ate(r.predicted, r.ground_truth);
  r.final_distance = std::hypot(r.predicted.back().x - r.ground_truth.back().x, r.predicted.back().y - r.ground_truth.back().y);
}

}  // namespace

json EpisodeRecord::to_json() const {
  json actions = json::array(), imagined = json::array(), seconds = json::array();
  for (const auto& s : steps) {
    seconds.push_back(s.seconds);
    actions.push_back(s.stop ? json("Stop") : json{s.action[0] * step_length, s.action[1] * step_length, s.action[2]});
    imagined.push_back(s.imagined);
  }
  json j = {{"dataset", dataset},   {"trajectory", trajectory}, {"first_frame", first_frame}, {"variant", variant},     {"episode", episode},
            {"success", success},   {"ate", ate},               {"ground_truth", pose_list(ground_truth)},
            {"predicted", pose_list(predicted)}, {"actions", actions}, {"imagined", imagined},
            {"step_seconds", seconds}, {"stopped", stopped}};
  if (view_failed) j["view_failed"] = true;  // the official code's GENERATION_FAILED
  return j;
}

EpisodeRecord run_episode(const Variant& v, const EpisodeTask& task, Backbone& backbone, MemoryStore& store, CodeCache& codes,
                          const worldmodel::ImageTokenizer& images, const EpisodeHooks& hooks) {
  const dataset::Episode& e = task.episode;
  EpisodeRecord rec;
  rec.dataset = task.dataset;
  rec.trajectory = e.trajectory;
  rec.first_frame = e.first_frame;
  rec.variant = v.name;
  rec.episode = episode_id(task.dataset, e.trajectory, v.name, e.first_frame);
  rec.step_length = e.step_length;
  rec.ground_truth = in_metres(e.poses, e.step_length);
  rec.start = rec.ground_truth.front();
  rec.goal = rec.ground_truth.back();

  RolloutInputs in;
  in.start = codes.codes(e.frames.front());
  in.goal = codes.codes(e.frames.back());
  in.start_pose = e.poses.front();
  in.episode = rec.episode;
  in.dataset = task.dataset;
  std::optional<SimulatedRobot> robot;
  if (v.closed_loop) {
    if (!task.generator) throw Error(task.dataset + ": closed-loop variant " + v.name + " needs a generated dataset");
    robot.emplace(*task.generator, e);
    in.execute = [&](const Eigen::Vector3d& a) { return robot->execute(a, images); };
  }
  if (hooks.on_start) hooks.on_start(rec);
  RolloutConfig config = v.config;
  if (hooks.on_step) config.on_step = [&](int t, const RolloutStep& s) { hooks.on_step(rec.episode, t, s); };
  const RolloutContext ctx{v.bundle->vocab, v.bundle->text, v.bundle->prompt_template, &images, v.bundle->world_anchor};
  RolloutResult r = rollout(ctx, backbone, store, in, config);
  if (robot) {
    r.poses.back() = robot->pose();
    rec.collisions = robot->collisions;
    rec.collision_steps = robot->collision_steps;
  }
  rec.predicted = in_metres(r.poses, e.step_length);
  rec.steps = std::move(r.steps);
  rec.stopped = r.stopped;
  rec.view_failed = r.view_failed;
  score(rec);
  if (hooks.on_end) hooks.on_end(rec);
  return rec;
}

std::uint64_t episode_id(const std::string& dataset, const std::string& trajectory, const std::string& variant, int first_frame) {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a: stable across runs and machines
  // Episodes that start at a trajectory's first frame keep the ids they always had.
  const std::string start = first_frame == 0 ? "" : "@" + std::to_string(first_frame);
  for (char ch : dataset + "\n" + trajectory + start + "\n" + variant) h = (h ^ static_cast<unsigned char>(ch)) * 1099511628211ull;
  return h;
}

}  // namespace uniwm::planner
