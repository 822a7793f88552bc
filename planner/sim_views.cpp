#include "planner/sim_views.h"

#include "worldmodel/error.h"
#include "worldmodel/json_file.h"

namespace uniwm::planner {

namespace fs = std::filesystem;

std::optional<sim::GenerateConfig> generator_of(const fs::path& dataset_dir) {
  const fs::path meta = dataset_dir / "dataset.json";
  if (!fs::exists(meta)) return std::nullopt;
  const nlohmann::json j = worldmodel::read_json_file(meta, "dataset description");
  sim::GenerateConfig g;
  try {
    g.style = sim::parse_style(j.at("style").get<std::string>());
    g.seed = j.at("seed").get<std::uint64_t>();
    g.trajectories_per_world = j.at("trajectories_per_world").get<int>();
    // Datasets written before benchmark v2 name neither: v1 from world 0.
    const std::string benchmark = j.value("benchmark", std::string("v1"));
    if (benchmark != "v1" && benchmark != "v2") throw Error(meta.string() + ": benchmark '" + benchmark + "' is neither v1 nor v2");
    g.benchmark = benchmark == "v1" ? 1 : 2;
    g.first_world = j.value("first_world", 0);
    g.task_steps = j.value("task_steps", g.task_steps);
    g.render.width = j.value("image_width", 64);
    g.render.height = j.value("image_height", 64);
  } catch (const nlohmann::json::exception& e) {
    throw Error(meta.string() + ": " + e.what());
  }
  return g;
}

std::vector<dataset::Episode> episodes_as_tasks(const fs::path& dir, std::vector<dataset::Episode>&& episodes, int task_steps) {
  const auto generator = generator_of(dir);
  if (!generator || generator->benchmark != 2) return std::move(episodes);
  const int steps = task_steps > 0 ? task_steps : generator->task_steps;
  std::vector<dataset::Episode> out;
  for (const auto& e : episodes) {
    if (e.steps() < steps)
      throw Error(dir.string() + ": trajectory " + e.trajectory + " has " + std::to_string(e.steps()) + " steps, fewer than the task length of " +
                  std::to_string(steps) + " (benchmark v2)");
    for (auto& t : dataset::tasks_of(e, steps)) out.push_back(std::move(t));
  }
  return out;
}

int trajectory_index(const std::string& name) {
  const auto pos = name.rfind('_');
  try {
    return std::stoi(name.substr(pos == std::string::npos ? 0 : pos + 1));
  } catch (const std::exception&) {
    throw Error("trajectory " + name + ": the name does not end in a generated trajectory's index");
  }
}

SimViews::SimViews(const std::vector<std::string>& data_dirs) {
  for (const auto& d : data_dirs)
    if (auto g = generator_of(d)) generators_[fs::path(d).filename().string()] = *g;
}

std::optional<cv::Mat> SimViews::render(const dataset::Episode& e, const sim::CameraPose& from, const sim::CameraPose& metres) {
  const auto g = generators_.find(e.dataset);
  if (g == generators_.end()) throw Error("trajectory " + e.trajectory + ": dataset " + e.dataset + " is not a generated one");
  const int index = trajectory_index(e.trajectory);
  Place& p = places_[{e.dataset, index / g->second.trajectories_per_world}];
  if (!p.world) {
    p.world = std::make_unique<sim::World>(sim::world_for(g->second, index));
    p.renderer = std::make_unique<sim::Renderer>(*p.world, g->second.render);
  }
  if (!p.world->segment_free(from.x, from.y, metres.x, metres.y, 0.1)) return std::nullopt;
  cv::Mat rgb;
  p.renderer->render(metres, rgb);
  return rgb;
}

}  // namespace uniwm::planner
