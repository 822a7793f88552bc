#pragma once
// The paper's preprocessing: per-step actions in the robot frame of step t (dx along the
// heading, dy to the left, dyaw counter-clockwise wrapped to (-pi, pi]), positions normalised
// by the dataset's average step length, backward motions filtered, short trajectories dropped,
// a seeded train/test split, and extraction of planner and world-model samples.
#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "dataset/trajectory.h"

namespace uniwm::dataset {

struct Pose2 {
  double x = 0, y = 0, yaw = 0;
};

double wrap_angle(double a);  // to (-pi, pi]
// The action that takes `from` to `to`, in the robot frame of `from`.
Eigen::Vector3d relative_action(const Pose2& from, const Pose2& to);
// Applies an action in the robot frame of p (the inverse of relative_action).
Pose2 apply_action(const Pose2& p, const Eigen::Vector3d& action);

// Published metric_waypoint_spacing (metres) of the known datasets; 0 when unknown.
double published_step_length(const std::string& dataset);
// step_length recorded in <dataset>/dataset.json (written by `uniwm sim generate`); 0 if none.
double recorded_step_length(const std::filesystem::path& dataset_dir);
// Mean distance between consecutive positions over the trajectories.
double measured_step_length(const std::vector<Trajectory>& trajectories);

// A usable stretch of a trajectory: poses normalised by the step length, and their actions.
struct Episode {
  std::string dataset;
  std::string trajectory;
  int first_frame = 0;         // index of poses[0] in the trajectory's frames
  double step_length = 1.0;    // metres per normalised unit
  std::vector<Pose2> poses;    // normalised: x / step_length, y / step_length, yaw (wrapped)
  std::vector<Eigen::Vector3d> actions;  // poses.size() - 1, normalised dx, dy; dyaw in radians
  std::vector<std::filesystem::path> frames;  // one per pose
  int steps() const { return static_cast<int>(actions.size()); }
};

struct PreprocessOptions {
  double step_length = 0.0;        // 0: the published value for the dataset, else the measured mean
  int min_steps = 3;               // shorter stretches are dropped
  double backward_tolerance = 0.0; // a step with dx < -tolerance (metres) counts as backward
};

// Splits a trajectory at backward steps and keeps the stretches of at least min_steps steps.
std::vector<Episode> preprocess(const Trajectory& trajectory, const std::string& dataset, double step_length,
                                const PreprocessOptions& options = {});
// Loads and preprocesses every trajectory of a dataset folder. Step length: the option, else
// dataset.json, else the published value for the folder's name, else the measured mean.
std::vector<Episode> load_episodes(const std::filesystem::path& dataset_dir, const PreprocessOptions& options = {});

// Benchmark v2's tasks from one episode: start = frame k * task_steps, goal = task_steps frames
// later or the episode's last frame, for k = 0, 1, ... (a last stretch shorter than min_steps
// is no task). Each task is an Episode of its own (first_frame says where it starts).
std::vector<Episode> tasks_of(const Episode& episode, int task_steps, int min_steps = 3);

// Deterministic split by seed: a trajectory goes to test when a seeded hash of its name falls
// below test_fraction, so the split does not depend on the order or number of trajectories.
bool in_test_split(const std::string& trajectory, double test_fraction, std::uint64_t seed);

// Planner sample: (start obs, goal obs, current obs, start pose) -> action at `current`, or Stop.
struct PlannerSample {
  const Episode* episode = nullptr;
  int start = 0, goal = 0, current = 0;  // indices into episode->poses / frames
  bool stop = false;                     // current == goal
  Eigen::Vector3d action = Eigen::Vector3d::Zero();
};
// World-model sample: the same context and action -> the next observation (frame current + 1).
struct WorldModelSample {
  const Episode* episode = nullptr;
  int start = 0, goal = 0, current = 0, next = 0;
  Eigen::Vector3d action = Eigen::Vector3d::Zero();
};

// Start = first pose, goal = last pose; one planner sample per step plus the final Stop, one
// world-model sample per step.
std::vector<PlannerSample> planner_samples(const Episode& episode);
std::vector<WorldModelSample> world_model_samples(const Episode& episode);

// The same for the segment start..goal of the episode (0 <= start < goal < poses): hindsight
// goal relabelling, as GNM/ViNT-style navigation training draws goals from the future frames
// of a trajectory. Throws when the segment is outside the episode.
std::vector<PlannerSample> planner_samples(const Episode& episode, int start, int goal);
std::vector<WorldModelSample> world_model_samples(const Episode& episode, int start, int goal);

// Every segment start < goal of the episode other than the whole one (0, last), in order.
std::vector<std::pair<int, int>> sub_segments(const Episode& episode);

}  // namespace uniwm::dataset
