#pragma once
// Pictures a person can read: a simulated episode drawn over its world's top-down map (walls,
// the start, the goal with its success radius, the recorded and the predicted path, where the
// robot stopped and where it touched a wall), and a strip of real views beside imagined ones.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "planner/episode_runner.h"
#include "sim/renderer.h"
#include "sim/world.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::planner {

struct EpisodeMapStyle {
  int pixels_per_metre = 28;
  double margin_m = 1.5;  // map shown around the episode's paths
  int min_side = 260;     // pixels, so that short episodes stay legible
};

// BGR image of the world around the episode, with a legend line at the top.
cv::Mat draw_episode_map(const sim::World& world, const EpisodeRecord& record, const EpisodeMapStyle& style = {});

// The episode's map with, below it, the views along the way, cell by cell per step: what the
// robot sees at each predicted pose (rendered in its world by `camera`) over the view the model
// imagined for that step (decoded by `images`; none for a Stop or a failed view). The goal view
// opens the first row.
cv::Mat draw_episode_sheet(const sim::World& world, const sim::RenderConfig& camera, const EpisodeRecord& record,
                           const worldmodel::ImageTokenizer& images, const EpisodeMapStyle& style = {});

// Rows of views scaled to `side` pixels each, with a label at the left of each row: e.g. the
// real views of an episode over the views the model imagined for the same steps. Rows may
// differ in length; empty views leave a grey cell.
cv::Mat view_strip(const std::vector<std::pair<std::string, std::vector<cv::Mat>>>& rows, int side = 128);

}  // namespace uniwm::planner
