#pragma once
// Paths and trajectories in a world: A* on the grid with clearance, string-pulling smoothing,
// trajectory sampling every fixed step with small noise, and a closed-loop simulator.
#include <Eigen/Core>
#include <optional>
#include <random>
#include <vector>

#include "sim/renderer.h"
#include "sim/world.h"

namespace uniwm::sim {

struct Point {
  double x = 0, y = 0;  // metres
};

// A* over free cells (8-connected, no corner cutting) whose centres keep `radius` clearance.
// Returns cell centres from start to goal, or nothing when no path exists.
std::optional<std::vector<Point>> plan_path(const World& world, Point start, Point goal, double radius);
// Removes waypoints while the straight segment between the remaining ones stays free.
std::vector<Point> smooth_path(const World& world, const std::vector<Point>& path, double radius);

struct TrajectoryConfig {
  double step_length = 0.5;  // metres between consecutive poses
  int min_steps = 5;
  int max_steps = 20;
  double radius = 0.3;           // robot radius, metres
  double position_noise = 0.02;  // metres (std)
  double heading_noise = 0.03;   // radians (std)
};

// Poses 0..n (n steps), collision-free, start and goal in free space; nothing after
// `attempts` failed tries.
std::optional<std::vector<CameraPose>> sample_trajectory(const World& world, std::mt19937_64& rng,
                                                         const TrajectoryConfig& config, int attempts = 200);

struct StepResult {
  CameraPose pose;
  bool collided = false;
};

// Closed loop: from a pose and an action (dx forward, dy left in metres, dyaw in radians, in
// the robot frame), the next pose; motion stops at the first contact and reports it.
class Simulator {
 public:
  Simulator(const World& world, RenderConfig render = {}, double radius = 0.3);
  void reset(const CameraPose& pose) { pose_ = pose; }
  const CameraPose& pose() const { return pose_; }
  StepResult step(const Eigen::Vector3d& action);
  void observe(cv::Mat& rgb, cv::Mat* depth = nullptr) const { renderer_.render(pose_, rgb, depth); }
  const World& world() const { return world_; }

 private:
  const World& world_;
  Renderer renderer_;
  double radius_;
  CameraPose pose_;
};

}  // namespace uniwm::sim
