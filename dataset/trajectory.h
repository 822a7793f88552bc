#pragma once
// One trajectory of a dataset in the visualnav-transformer layout:
// <dataset>/<trajectory>/{0.jpg ... N.jpg, traj_data.pkl} with `position` (T, 2), `yaw` (T,)
// or (T, 1) and an optional `delta` (T-1, 3).
#include <Eigen/Core>
#include <filesystem>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace uniwm::dataset {

struct Trajectory {
  std::string name;  // folder name
  std::filesystem::path dir;
  Eigen::MatrixX2d position;               // (T, 2)
  Eigen::VectorXd yaw;                     // (T)
  std::optional<Eigen::MatrixX3d> delta;   // (T-1, 3) when stored
  std::vector<std::filesystem::path> frame_files;  // 0..T-1

  int length() const { return static_cast<int>(yaw.size()); }
  // Reads frame i as 8-bit BGR; throws naming the trajectory and frame.
  cv::Mat frame(int i) const;
};

// Loads traj_data.pkl and checks that frames 0..T-1 exist (as .jpg, .jpeg or .png).
Trajectory load_trajectory(const std::filesystem::path& dir);
// Every sub-folder holding a traj_data.pkl, sorted by name.
std::vector<std::filesystem::path> list_trajectories(const std::filesystem::path& dataset_dir);

enum class ImageFormat { Jpeg, Png };

// Writes a trajectory folder: traj_data.pkl (pickle protocol 4, float64 numpy arrays that
// Python's pickle + numpy load) and frames 0..T-1. Atomic per file; durable also fsyncs each
// file (bulk generation turns that off: a crash there loses only regenerable data).
void write_trajectory(const std::filesystem::path& dir, const Eigen::MatrixX2d& position, const Eigen::VectorXd& yaw,
                      const std::vector<cv::Mat>& frames, ImageFormat format = ImageFormat::Jpeg, int jpeg_quality = 95,
                      bool durable = true);

}  // namespace uniwm::dataset
