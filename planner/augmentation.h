#pragma once
// Training-time augmentation of planner and world-model samples:
// - hindsight goal relabelling: a fraction of the draws take a sub-segment of a trajectory as
//   the task (its first frame the start, a later frame the goal), so the planner sees many
//   more (start, goal) pairs and Stop decisions than one per trajectory;
// - current-observation code noise: each image code of the current observation is replaced,
//   with a probability, by one of its nearest codebook neighbours. At inference the current
//   observation is the model's own imagination, never an exact copy of a real frame, so a
//   planner trained only on exact frames learns "Stop when current == goal token for token"
//   and never stops on imagined frames;
// - pose perturbation (generated datasets only): the current view is rendered at a pose a
//   little off the recorded one, and the target becomes the move from there to the next
//   recorded pose (or Stop at the goal, where the offset stays inside the success radius).
//   The recorded views alone show Stop only from exactly the goal pose and never show how to
//   get back onto the path, which is all a closed-loop robot ever sees.
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "dataset/preprocess.h"
#include "worldmodel/parameters.h"

namespace uniwm::planner {

// A step turns when its recorded |dyaw| exceeds this (radians): the probes' and the samplers' line.
inline constexpr double kTurningYaw = 0.15;

struct Augmentation {
  double subgoal_fraction = 0.0;   // share of draws that use a relabelled sub-segment
  double current_code_noise = 0.0; // per-code replacement probability on the current observation
  int noise_neighbours = 8;        // replacements come from this many nearest codes
  // Share of planner draws turned into a Stop contrast: the drawn task's goal view (Stop) or
  // the view one step before it (the last move), half and half. Stop is otherwise one sample
  // per task, too rare a signal for the goal comparison to be learnt.
  double stop_contrast = 0.0;
  double pose_perturbation = 0.0;  // share of planner draws whose current view is re-rendered off the path
  double perturb_position = 0.2;   // metres, at most (uniform over the disc)
  double perturb_yaw = 0.15;       // radians, at most (uniform)
  // Metres; 0: off. When set, an off-path view is labelled by where it was rendered: Stop within
  // this distance of the goal position, whichever frame it was drawn from, else a move (to the
  // goal itself when drawn at the goal). Without it a view 0.25 m from the goal is Stop when
  // drawn from the goal frame and a move when drawn from the one before: contradictory labels
  // exactly where a closed-loop robot has to decide.
  double stop_radius = 0.0;
  // Planner samples of turning steps (|dyaw| > kTurningYaw) are put this many times into the
  // planner pools. Turns are 11-14 % of v2's steps, and a planner trained on the natural mix
  // decodes straight ahead even where the view shows the turn (docs/RESULTS.md, Benchmark v2).
  int turn_repeats = 1;
  // Share of planner and of world-model draws whose current view is the model's own imagination
  // (planner/imagined_views.h): a task of `imagined_view_files` at a frame after its start, its
  // target the recorded move or Stop, or the real next view. Open loop the planner sees nothing
  // else, and the world model's rollout lags behind the real views (0: off).
  double imagined_views = 0.0;
  std::vector<std::string> imagined_view_files;

  static Augmentation from_json(const nlohmann::json& j, const std::string& where);
  nlohmann::json to_json() const;
  bool perturbs() const { return current_code_noise > 0.0; }
};

// The target of an off-path planner sample rendered at `at` (normalised like the episode's poses)
// under a stop radius (normalised, > 0): see Augmentation::stop_radius.
void relabel_off_path(dataset::PlannerSample& sample, const dataset::Pose2& at, double stop_radius);

// For each code, the indices of its `n` nearest other codes by the given distance matrix,
// nearest first.
std::vector<std::vector<int>> nearest_codes(const worldmodel::RowMatrix& distance, int n);

// Replaces each code with probability p by a uniformly chosen entry of its neighbour list.
void perturb_codes(std::vector<int>& codes, const std::vector<std::vector<int>>& neighbours, double p, std::mt19937_64& rng);

}  // namespace uniwm::planner
