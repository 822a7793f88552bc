#include "sim/generator.h"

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
  return World::generate(c.style, mix(c.seed, 1000003ull * static_cast<std::uint64_t>(c.style) + index / c.trajectories_per_world));
}

void generate_dataset(const GenerateConfig& c, const std::filesystem::path& out, const std::function<void(int, int)>& progress) {
  if (c.trajectories < 1) throw UsageError("--trajectories must be at least 1");
  if (c.trajectories_per_world < 1) throw UsageError("trajectories per world must be at least 1");
  std::filesystem::create_directories(out);
  const std::string style = style_name(c.style);
  for (int w0 = 0; w0 < c.trajectories; w0 += c.trajectories_per_world) {
    const World world = world_for(c, w0);
    const Renderer renderer(world, c.render);
    for (int i = w0; i < std::min(c.trajectories, w0 + c.trajectories_per_world); ++i) {
      std::mt19937_64 rng(mix(c.seed ^ 0xA5A5A5A5ull, static_cast<std::uint64_t>(i)));
      auto poses = sample_trajectory(world, rng, c.trajectory);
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
  const nlohmann::json meta = {{"generator", "uniwm sim generate"},
                               {"style", style},
                               {"held_out", is_held_out(c.style)},
                               {"seed", c.seed},
                               {"trajectories", c.trajectories},
                               {"trajectories_per_world", c.trajectories_per_world},
                               {"step_length", c.trajectory.step_length},
                               {"image_width", c.render.width},
                               {"image_height", c.render.height},
                               {"fov_deg", c.render.fov_deg}};
  worldmodel::write_json_file(out / "dataset.json", meta);
}

}  // namespace uniwm::sim
