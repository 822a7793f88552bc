#include "sim/generator.h"

#include <algorithm>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "worldmodel/json_file.h"
#include "worldmodel/error.h"

namespace uniwm::sim {

namespace {
std::uint64_t mix(std::uint64_t a, std::uint64_t b) {
  std::uint64_t h = a * 0x9E3779B97F4A7C15ull + b + 0x632BE59BD9B4E019ull;
  h = (h ^ (h >> 30)) * 0xBF58476D1CE4E5B9ull;
  h = (h ^ (h >> 27)) * 0x94D049BB133111EBull;
  return h ^ (h >> 31);
}
}  // namespace

World world_for(const GenerateConfig& c, int index) {
  const std::uint64_t world = static_cast<std::uint64_t>(c.first_world) + static_cast<std::uint64_t>(index / c.trajectories_per_world);
  // v1's numbering unchanged; v2's worlds are others for the same seed.
  const std::uint64_t salt = c.benchmark == 1 ? 0 : 0x5EED0000ull * static_cast<std::uint64_t>(c.benchmark);
  return World::generate(c.style, mix(c.seed ^ salt, 1000003ull * static_cast<std::uint64_t>(c.style) + world));
}

namespace {
std::optional<std::vector<CameraPose>> trajectory_for(const GenerateConfig& c, const World& world, std::mt19937_64& rng) {
  if (c.benchmark == 1) return sample_trajectory(world, rng, c.trajectory);
  DrivingConfig d = c.driving;
  d.step_length = c.trajectory.step_length;
  d.min_steps = std::max(d.min_steps, c.task_steps + 1);
  return drive_trajectory(world, rng, d);
}
}  // namespace

void generate_dataset(const GenerateConfig& c, const std::filesystem::path& out, const std::function<void(int, int)>& progress) {
  if (c.trajectories < 1) throw UsageError("--trajectories must be at least 1");
  if (c.trajectories_per_world < 1) throw UsageError("trajectories per world must be at least 1");
  if (c.benchmark < 1 || c.benchmark > kBenchmarkVersions) throw UsageError("--benchmark must be v1 or v2, not v" + std::to_string(c.benchmark));
  const int worlds = (c.trajectories + c.trajectories_per_world - 1) / c.trajectories_per_world;
  if (c.first_world < 0 || c.first_world > kWorldsPerStyle - worlds)
    throw UsageError("--first-world " + std::to_string(c.first_world) + " with " + std::to_string(worlds) + " world(s) runs past the " +
                     std::to_string(kWorldsPerStyle) + " worlds of a style (0 to " + std::to_string(kWorldsPerStyle - 1) + ")");
  if (c.benchmark == 2 && (c.task_steps < 1 || c.task_steps >= c.driving.max_steps))
    throw UsageError("v2: the task length (" + std::to_string(c.task_steps) + " steps) must be at least 1 and shorter than a trajectory's " +
                     std::to_string(c.driving.max_steps) + " steps at most");
  std::filesystem::create_directories(out);
  const std::string style = style_name(c.style);
  for (int w0 = 0; w0 < c.trajectories; w0 += c.trajectories_per_world) {
    const World world = world_for(c, w0);
    const Renderer renderer(world, c.render);
    for (int i = w0; i < std::min(c.trajectories, w0 + c.trajectories_per_world); ++i) {
      std::mt19937_64 rng(mix(c.seed ^ 0xA5A5A5A5ull, static_cast<std::uint64_t>(i)));
      auto poses = trajectory_for(c, world, rng);
      if (!poses) throw Error("sim: no collision-free trajectory found in world " + std::to_string(world.seed()) + " for trajectory " + std::to_string(i));
      Eigen::MatrixX2d position(static_cast<Eigen::Index>(poses->size()), 2);
      Eigen::VectorXd yaw(static_cast<Eigen::Index>(poses->size()));
      std::vector<cv::Mat> frames;
      for (std::size_t k = 0; k < poses->size(); ++k) {
        position(static_cast<Eigen::Index>(k), 0) = (*poses)[k].x;
        position(static_cast<Eigen::Index>(k), 1) = (*poses)[k].y;
        yaw[static_cast<Eigen::Index>(k)] = (*poses)[k].yaw;
        cv::Mat rgb;
        renderer.render((*poses)[k], rgb);
        frames.push_back(rgb);
      }
      char name[96];
      std::snprintf(name, sizeof name, "%s_s%llu_%05d", style.c_str(), static_cast<unsigned long long>(c.seed), i);
      dataset::write_trajectory(out / name, position, yaw, frames, c.format, 95, false);
      if (progress) progress(i + 1, c.trajectories);
    }
  }
  nlohmann::json meta = {{"generator", "uniwm sim generate"},
                               {"benchmark", "v" + std::to_string(c.benchmark)},
                               {"style", style},
                               {"held_out", is_held_out(c.style)},
                               {"seed", c.seed},
                               {"trajectories", c.trajectories},
                               {"trajectories_per_world", c.trajectories_per_world},
                               {"step_length", c.trajectory.step_length},
                               {"image_width", c.render.width},
                               {"image_height", c.render.height},
                               {"fov_deg", c.render.fov_deg},
                               {"first_world", c.first_world},
                               {"worlds", worlds}};
  if (c.benchmark == 2) meta["task_steps"] = c.task_steps;
  worldmodel::write_json_file(out / "dataset.json", meta);
}

}  // namespace uniwm::sim
