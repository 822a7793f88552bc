#pragma once
// Egocentric raycasting renderer (one DDA ray per image column, floor and ceiling cast per
// pixel): RGB (8-bit BGR, OpenCV order) and depth (float metres along the view axis, 0 where
// nothing is hit) at a configurable resolution and horizontal field of view.
#include <opencv2/core.hpp>

#include "sim/textures.h"
#include "sim/world.h"

namespace uniwm::sim {

struct CameraPose {
  double x = 0, y = 0, yaw = 0;  // metres, radians (counter-clockwise from +x)
};

struct RenderConfig {
  int width = 64;
  int height = 64;
  double fov_deg = 90.0;
  double max_range = 40.0;  // metres
};

class Renderer {
 public:
  Renderer(const World& world, RenderConfig config = {});
  // Renders into rgb (CV_8UC3) and, when given, depth (CV_32F).
  void render(const CameraPose& pose, cv::Mat& rgb, cv::Mat* depth = nullptr) const;
  const RenderConfig& config() const { return config_; }

 private:
  const World& world_;
  RenderConfig config_;
  Textures textures_;
};

}  // namespace uniwm::sim
