#pragma once
// Visited space of one episode in an OctoMap OcTree: every pose and the straight segment to the
// next one mark their voxels occupied ("visited"); depth rays, when an observation carries
// them, mark free space up to the hit and the hit occupied. Statistics for diagnostics; .bt
// files for octovis.
#include <filesystem>
#include <memory>
#include <vector>  // before OcTreeKey.h, which uses std::vector without including it

#include <octomap/OcTreeKey.h>

namespace octomap {
class OcTree;
}

namespace uniwm::gateway {

struct VisitedStats {
  int poses = 0;
  int revisits = 0;          // poses that landed in a voxel visited earlier in the episode
  std::size_t visited_voxels = 0;
  double coverage_m2 = 0;    // visited voxels x voxel footprint
  double path_length_m = 0;
};

class VisitedSpace {
 public:
  explicit VisitedSpace(double resolution = 0.25, double height = 0.25);
  ~VisitedSpace();
  VisitedSpace(VisitedSpace&&) noexcept;
  VisitedSpace& operator=(VisitedSpace&&) noexcept;

  void add_pose(double x, double y);
  // Depth rays from the camera at (x, y, height) with heading yaw: one range per image column
  // over the horizontal field of view (radians); ranges <= 0 or beyond max_range are misses.
  void add_depth_row(double x, double y, double yaw, const std::vector<float>& ranges, double fov, double max_range);
  const VisitedStats& stats() const { return stats_; }
  void write_bt(const std::filesystem::path& path) const;  // octovis-readable binary tree
  const octomap::OcTree& tree() const { return *tree_; }

 private:
  void visit(const octomap::OcTreeKey& key);

  std::unique_ptr<octomap::OcTree> tree_;
  octomap::KeySet visited_;  // voxels the robot passed through (depth hits are not visits)
  double height_;
  bool has_last_ = false;
  double last_x_ = 0, last_y_ = 0;
  VisitedStats stats_;
};

}  // namespace uniwm::gateway
