#pragma once
// Writes a built-in benchmark dataset in the visualnav-transformer layout: worlds of one style,
// trajectories sampled in them, frames rendered at every pose. Deterministic for a seed.
#include <cstdint>
#include <filesystem>
#include <functional>

#include "dataset/trajectory.h"
#include "sim/driving.h"
#include "sim/navigation.h"

namespace uniwm::sim {

// 1: trajectories are shortest paths between random points (the first benchmark, kept as it
// is). 2: trajectories are driven along free space as an operator records them (sim/driving.h),
// evaluated as tasks of at most task_steps steps.
inline constexpr int kBenchmarkVersions = 2;
// Worlds a style has (world_for numbers them 0 .. kWorldsPerStyle - 1; past that its seeds would
// run into the next style's worlds).
inline constexpr int kWorldsPerStyle = 1000003;

struct GenerateConfig {
  Style style = Style::Corridor;
  int benchmark = 1;
  int trajectories = 10;
  std::uint64_t seed = 0;
  int trajectories_per_world = 10;
  // Worlds are numbered from this one: a test set in worlds no training set has seen starts past
  // the training set's worlds (its trajectories / trajectories_per_world).
  int first_world = 0;
  int task_steps = 10;  // v2: the length of the evaluation tasks cut from each trajectory
  RenderConfig render;
  TrajectoryConfig trajectory;
  DrivingConfig driving;
  dataset::ImageFormat format = dataset::ImageFormat::Png;
};

// Trajectory folders <style>_s<seed>_<index> and dataset.json (style, seed, step length).
// progress(done, total) is called after each trajectory.
void generate_dataset(const GenerateConfig& config, const std::filesystem::path& out,
                      const std::function<void(int, int)>& progress = {});

// The world trajectory `index` of a generated dataset lives in (for closed-loop evaluation).
World world_for(const GenerateConfig& config, int index);

}  // namespace uniwm::sim
