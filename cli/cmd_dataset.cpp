// uniwm dataset {show, stats}: the visualnav-transformer dataset layout.
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli/commands.h"
#include "dataset/preprocess.h"
#include "dataset/trajectory.h"
#include "worldmodel/error.h"

namespace uniwm::cli {

void add_dataset_commands(CLI::App& app, Action& run) {
  auto* group = app.add_subcommand("dataset", "Datasets in the visualnav-transformer layout: show, stats");
  group->require_subcommand(1);
  {
    auto* cmd = group->add_subcommand("show", "Print one trajectory's poses");
    auto dir = std::make_shared<std::string>();
    auto as_json = std::make_shared<bool>(false);
    cmd->add_option("trajectory", *dir, "trajectory folder")->required();
    cmd->add_flag("--json", *as_json, "JSON: {\"position\": [[x, y], ...], \"yaw\": [...], \"frames\": N}");
    cmd->callback([&run, dir, as_json] {
      run = [dir, as_json] {
        const auto t = dataset::load_trajectory(*dir);
        nlohmann::json pos = nlohmann::json::array(), yaw = nlohmann::json::array();
        for (int i = 0; i < t.length(); ++i) {
          pos.push_back({t.position(i, 0), t.position(i, 1)});
          yaw.push_back(t.yaw[i]);
        }
        if (*as_json) {
          std::cout << nlohmann::json{{"position", pos}, {"yaw", yaw}, {"frames", t.frame_files.size()}}.dump() << "\n";
          return;
        }
        std::cout << t.name << ": " << t.length() << " frames\n";
        for (int i = 0; i < t.length(); ++i)
          std::cout << i << "\t" << t.position(i, 0) << "\t" << t.position(i, 1) << "\t" << t.yaw[i] << "\n";
      };
    });
  }
  {
    auto* cmd = group->add_subcommand("stats", "Trajectory count, lengths, mean step length and image sizes");
    auto dir = std::make_shared<std::string>();
    cmd->add_option("dataset", *dir, "dataset folder")->required();
    cmd->callback([&run, dir] {
      run = [dir] {
        std::vector<dataset::Trajectory> trajs;
        for (const auto& p : dataset::list_trajectories(*dir)) trajs.push_back(dataset::load_trajectory(p));
        if (trajs.empty()) throw Error(*dir + ": no trajectory (no sub-folder with traj_data.pkl)");
        int min_len = 1 << 30, max_len = 0;
        long frames = 0;
        std::map<std::string, int> sizes;
        for (const auto& t : trajs) {
          min_len = std::min(min_len, t.length());
          max_len = std::max(max_len, t.length());
          frames += t.length();
          const cv::Mat f = t.frame(0);
          sizes[std::to_string(f.cols) + "x" + std::to_string(f.rows)]++;
        }
        nlohmann::json j = {{"trajectories", trajs.size()},
                            {"frames", frames},
                            {"length_min", min_len},
                            {"length_max", max_len},
                            {"length_mean", static_cast<double>(frames) / trajs.size()},
                            {"mean_step_length", dataset::measured_step_length(trajs)},
                            {"image_sizes", sizes}};
        const double published = dataset::published_step_length(std::filesystem::path(*dir).filename().string());
        if (published > 0) j["published_step_length"] = published;
        std::cout << j.dump(2) << "\n";
      };
    });
  }
}

}  // namespace uniwm::cli
