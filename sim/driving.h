#pragma once
// Benchmark v2's trajectories, driven the way the paper's datasets were recorded: an operator
// drives a robot forward along free space, turning smoothly where the space turns and around
// obstacles, choosing a branch at junctions, never planning a detour over the map. The turn at
// each step is a consequence of what lies ahead, so it can be seen in the view.
#include <optional>
#include <random>
#include <vector>

#include "sim/renderer.h"
#include "sim/world.h"

namespace uniwm::sim {

struct DrivingConfig {
  double step_length = 0.5;       // metres between consecutive poses
  int min_steps = 11;             // a trajectory holds at least one whole 10-step task
  int max_steps = 60;
  double radius = 0.3;            // robot radius, metres
  double max_turn = 0.6;          // radians per step, at most
  double lookahead = 4.0;         // metres of free space the operator looks for
  double turn_cost = 0.8;         // metres of lookahead a radian of turning is worth
  double smoothness_cost = 0.5;   // metres per radian of change from the last turn
  double revisit_cost = 1.5;      // metres, for heading into cells already driven through
  double preference_noise = 0.04; // radians per step of the operator's drifting preference (junctions)
  double position_noise = 0.02;   // metres (std)
  double heading_noise = 0.02;    // radians (std)
};

// Free distance (metres, up to `limit`) a disc of `radius` can travel from (x, y) along `heading`.
double free_run(const World& world, double x, double y, double heading, double radius, double limit);

// Poses 0..n (min_steps <= n <= max_steps), collision-free, each facing its direction of travel;
// nothing after `attempts` starts that led to a dead end too soon.
std::optional<std::vector<CameraPose>> drive_trajectory(const World& world, std::mt19937_64& rng, const DrivingConfig& config,
                                                        int attempts = 200);

}  // namespace uniwm::sim
