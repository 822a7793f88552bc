#pragma once
// Writes a built-in benchmark dataset in the visualnav-transformer layout: worlds of one style,
// trajectories sampled in them, frames rendered at every pose. Deterministic for a seed.
#include <cstdint>
#include <filesystem>
#include <functional>

#include "dataset/trajectory.h"
#include "sim/navigation.h"

namespace uniwm::sim {

struct GenerateConfig {
  Style style = Style::Corridor;
  int trajectories = 10;
  std::uint64_t seed = 0;
  int trajectories_per_world = 10;
  RenderConfig render;
  TrajectoryConfig trajectory;
  dataset::ImageFormat format = dataset::ImageFormat::Png;
};

// Trajectory folders <style>_s<seed>_<index> and dataset.json (style, seed, step length).
// progress(done, total) is called after each trajectory.
void generate_dataset(const GenerateConfig& config, const std::filesystem::path& out,
                      const std::function<void(int, int)>& progress = {});

// The world trajectory `index` of a generated dataset lives in (for closed-loop evaluation).
World world_for(const GenerateConfig& config, int index);

}  // namespace uniwm::sim
