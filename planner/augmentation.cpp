#include "planner/augmentation.h"
#include "worldmodel/json_file.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "worldmodel/error.h"

namespace uniwm::planner {

using json = nlohmann::json;

Augmentation Augmentation::from_json(const json& j, const std::string& where) {
  if (!j.is_object()) throw Error(where + ": field 'augment' is not an object");
  worldmodel::reject_unknown_keys(j, {"subgoal_fraction", "current_code_noise", "noise_neighbours", "pose_perturbation",
                                      "stop_contrast",    "perturb_position",   "perturb_yaw",      "stop_radius",
                                      "turn_repeats",     "imagined_views",     "imagined_view_files"}, where, "augment");
  Augmentation a;
  a.subgoal_fraction = j.value("subgoal_fraction", a.subgoal_fraction);
  a.current_code_noise = j.value("current_code_noise", a.current_code_noise);
  a.noise_neighbours = j.value("noise_neighbours", a.noise_neighbours);
  a.pose_perturbation = j.value("pose_perturbation", a.pose_perturbation);
  a.stop_contrast = j.value("stop_contrast", a.stop_contrast);
  if (!(a.stop_contrast >= 0.0 && a.stop_contrast <= 1.0)) throw Error(where + ": field 'augment.stop_contrast' must be in [0, 1]");
  a.perturb_position = j.value("perturb_position", a.perturb_position);
  a.perturb_yaw = j.value("perturb_yaw", a.perturb_yaw);
  a.stop_radius = j.value("stop_radius", a.stop_radius);
  if (!(a.stop_radius >= 0.0)) throw Error(where + ": field 'augment.stop_radius' must not be negative");
  if (!(a.pose_perturbation >= 0.0 && a.pose_perturbation <= 1.0))
    throw Error(where + ": field 'augment.pose_perturbation' must be in [0, 1]");
  if (!(a.perturb_position >= 0.0) || !(a.perturb_yaw >= 0.0))
    throw Error(where + ": fields 'augment.perturb_position' and 'augment.perturb_yaw' must not be negative");
  if (!(a.subgoal_fraction >= 0.0 && a.subgoal_fraction <= 1.0))
    throw Error(where + ": field 'augment.subgoal_fraction' must be in [0, 1]");
  if (!(a.current_code_noise >= 0.0 && a.current_code_noise <= 1.0))
    throw Error(where + ": field 'augment.current_code_noise' must be in [0, 1]");
  if (a.noise_neighbours < 1) throw Error(where + ": field 'augment.noise_neighbours' must be at least 1");
  a.turn_repeats = j.value("turn_repeats", a.turn_repeats);
  if (a.turn_repeats < 1 || a.turn_repeats > 100) throw Error(where + ": field 'augment.turn_repeats' must be in [1, 100]");
  a.imagined_views = j.value("imagined_views", a.imagined_views);
  if (!(a.imagined_views >= 0.0 && a.imagined_views <= 1.0)) throw Error(where + ": field 'augment.imagined_views' must be in [0, 1]");
  if (j.contains("imagined_view_files")) {
    if (!j["imagined_view_files"].is_array()) throw Error(where + ": field 'augment.imagined_view_files' must be an array of file names");
    for (const auto& f : j["imagined_view_files"]) {
      if (!f.is_string()) throw Error(where + ": field 'augment.imagined_view_files' must be an array of file names");
      a.imagined_view_files.push_back(f.get<std::string>());
    }
  }
  if ((a.imagined_views > 0.0) != !a.imagined_view_files.empty())
    throw Error(where + ": fields 'augment.imagined_views' (> 0) and 'augment.imagined_view_files' (not empty) go together");
  return a;
}

json Augmentation::to_json() const {
  return {{"subgoal_fraction", subgoal_fraction}, {"current_code_noise", current_code_noise}, {"noise_neighbours", noise_neighbours},
          {"stop_contrast", stop_contrast}, {"pose_perturbation", pose_perturbation}, {"perturb_position", perturb_position}, {"perturb_yaw", perturb_yaw},
          {"stop_radius", stop_radius}, {"turn_repeats", turn_repeats},
          {"imagined_views", imagined_views}, {"imagined_view_files", imagined_view_files}};
}

void relabel_off_path(dataset::PlannerSample& s, const dataset::Pose2& at, double stop_radius) {
  const auto& goal = s.episode->poses.at(static_cast<std::size_t>(s.goal));
  if (std::hypot(at.x - goal.x, at.y - goal.y) <= stop_radius) {
    s.stop = true;
    s.action = Eigen::Vector3d::Zero();
    return;
  }
  const bool at_goal_frame = s.current == s.goal;
  s.stop = false;
  s.action = dataset::relative_action(at, s.episode->poses.at(static_cast<std::size_t>(at_goal_frame ? s.goal : s.current + 1)));
}

std::vector<std::vector<int>> nearest_codes(const worldmodel::RowMatrix& distance, int n) {
  const int k = static_cast<int>(distance.rows());
  if (distance.cols() != k) throw Error("nearest_codes: the codebook distance matrix is not square");
  const int take = std::min(n, k - 1);
  std::vector<std::vector<int>> out(static_cast<std::size_t>(k));
  std::vector<int> idx;
  for (int c = 0; c < k; ++c) {
    idx.resize(static_cast<std::size_t>(k));
    std::iota(idx.begin(), idx.end(), 0);
    // Ties break by index so the table does not depend on the sort implementation.
    auto closer = [&](int a, int b) {
      const float da = distance(c, a), db = distance(c, b);
      return da != db ? da < db : a < b;
    };
    idx.erase(idx.begin() + c);
    std::partial_sort(idx.begin(), idx.begin() + take, idx.end(), closer);
    out[static_cast<std::size_t>(c)].assign(idx.begin(), idx.begin() + take);
  }
  return out;
}

void perturb_codes(std::vector<int>& codes, const std::vector<std::vector<int>>& neighbours, double p, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int& code : codes) {
    if (!(u(rng) < p)) continue;
    if (code < 0 || code >= static_cast<int>(neighbours.size()))
      throw Error("perturb_codes: image code " + std::to_string(code) + " is outside the codebook of " +
                              std::to_string(neighbours.size()));
    const auto& near = neighbours[static_cast<std::size_t>(code)];
    if (near.empty()) continue;
    code = near[std::uniform_int_distribution<std::size_t>(0, near.size() - 1)(rng)];
  }
}

}  // namespace uniwm::planner
