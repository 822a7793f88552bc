#include "gateway/visited_space.h"

#include <cmath>
#include <octomap/OcTree.h>
#include <set>

#include "worldmodel/error.h"

namespace uniwm::gateway {

VisitedSpace::VisitedSpace(double resolution, double height) : tree_(std::make_unique<octomap::OcTree>(resolution)), height_(height) {
  if (!(resolution > 0)) throw Error("visited space: resolution must be positive");
}
VisitedSpace::~VisitedSpace() = default;
VisitedSpace::VisitedSpace(VisitedSpace&&) noexcept = default;
VisitedSpace& VisitedSpace::operator=(VisitedSpace&&) noexcept = default;

void VisitedSpace::visit(const octomap::OcTreeKey& key) {
  tree_->updateNode(key, true);
  visited_.insert(key);
}

void VisitedSpace::add_pose(double x, double y) {
  if (!std::isfinite(x) || !std::isfinite(y)) throw Error("visited space: pose is not finite");
  const octomap::point3d p(static_cast<float>(x), static_cast<float>(y), static_cast<float>(height_));
  octomap::OcTreeKey key;
  if (!tree_->coordToKeyChecked(p, key)) throw Error("visited space: pose outside the map's range");
  if (visited_.count(key)) ++stats_.revisits;
  if (has_last_) {
    octomap::KeyRay ray;
    const octomap::point3d from(static_cast<float>(last_x_), static_cast<float>(last_y_), static_cast<float>(height_));
    if (tree_->computeRayKeys(from, p, ray))
      for (const auto& k : ray) visit(k);
    stats_.path_length_m += std::hypot(x - last_x_, y - last_y_);
  }
  visit(key);
  has_last_ = true;
  last_x_ = x;
  last_y_ = y;
  ++stats_.poses;
  stats_.visited_voxels = visited_.size();
  const double r = tree_->getResolution();
  stats_.coverage_m2 = static_cast<double>(visited_.size()) * r * r;
}

void VisitedSpace::add_depth_row(double x, double y, double yaw, const std::vector<float>& ranges, double fov, double max_range) {
  const octomap::point3d origin(static_cast<float>(x), static_cast<float>(y), static_cast<float>(height_));
  octomap::Pointcloud cloud;
  const int n = static_cast<int>(ranges.size());
  for (int i = 0; i < n; ++i) {
    const float d = ranges[i];
    if (!(d > 0) || d > max_range) continue;
    const double a = yaw + fov / 2 - fov * (i + 0.5) / n;  // left to right
    cloud.push_back(static_cast<float>(x + d * std::cos(a)), static_cast<float>(y + d * std::sin(a)), static_cast<float>(height_));
  }
  tree_->insertPointCloud(cloud, origin, max_range);
}

void VisitedSpace::write_bt(const std::filesystem::path& path) const {
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path());
  if (!tree_->writeBinary(path.string())) throw Error(path.string() + ": cannot write the OctoMap file");
}

}  // namespace uniwm::gateway
