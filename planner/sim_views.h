#pragma once
// Views of generated (built-in benchmark) trajectories rendered at any pose, in the simulator
// world each trajectory was generated in (its dataset.json names the generator). Training uses
// them to show the planner poses off the recorded path; evaluation, to drive closed loop.
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "dataset/preprocess.h"
#include "sim/generator.h"
#include "sim/renderer.h"

namespace uniwm::planner {

// The generator of a dataset folder written by `uniwm sim generate`, or nothing for other data.
std::optional<sim::GenerateConfig> generator_of(const std::filesystem::path& dataset_dir);
// The index in a generated trajectory's name (<style>_s<seed>_<index>).
int trajectory_index(const std::string& name);
// A dataset's episodes as they are evaluated and trained on: benchmark v2's trajectories cut
// into their tasks (dataset::tasks_of, of `task_steps` steps, 0 = the dataset's own), every
// other episode as it is. A v2 trajectory shorter than the task is an error naming it.
std::vector<dataset::Episode> episodes_as_tasks(const std::filesystem::path& dataset_dir, std::vector<dataset::Episode>&& episodes,
                                                int task_steps = 0);

class SimViews {
 public:
  // Datasets without a dataset.json are simply not covered.
  explicit SimViews(const std::vector<std::string>& data_dirs);
  bool covers(const dataset::Episode& e) const { return generators_.count(e.dataset) > 0; }
  // The view from `metres` (x, y in metres, yaw), or nothing when the straight move from
  // `from` to there is not free (the camera would sit in or behind a wall).
  std::optional<cv::Mat> render(const dataset::Episode& e, const sim::CameraPose& from, const sim::CameraPose& metres);

 private:
  struct Place {
    std::unique_ptr<sim::World> world;
    std::unique_ptr<sim::Renderer> renderer;
  };
  std::map<std::string, sim::GenerateConfig> generators_;  // by dataset name (Episode::dataset)
  std::map<std::pair<std::string, int>, Place> places_;     // by dataset and world index
};

}  // namespace uniwm::planner
