#pragma once
// Navigation metrics (SR, ATE, RPE as the paper and evo define them) and image metrics
// (Gaussian SSIM with scikit-image's semantics, PSNR).
#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "dataset/preprocess.h"

namespace uniwm::planner {

using dataset::Pose2;

// Success: the final position lies within `threshold` (the dataset's average step) of the goal.
bool success(const Pose2& final_pose, const Pose2& goal, double threshold);

// Trajectories of unequal length are compared index by index after padding the shorter one
// with its last pose (a robot that stopped stays where it is).
// ATE: RMSE over poses of |p_est - p_ref| (translation, no alignment).
double ate(const std::vector<Pose2>& estimate, const std::vector<Pose2>& reference);
struct Rpe {
  double translation = 0;  // RMSE over consecutive pairs of |t(E_i)|
  double rotation = 0;     // RMSE of |R(E_i) - I|_F
};
// E_i = inv(inv(Q_i) Q_{i+1}) (inv(P_i) P_{i+1}), Q the reference, P the estimate (delta = 1).
Rpe rpe(const std::vector<Pose2>& estimate, const std::vector<Pose2>& reference);

// The 95 % percentile-bootstrap interval of the mean of `values` (e.g. per-episode success as
// 0/1): `resamples` draws with replacement, seeded, so the same episodes give the same interval.
// Empty: {0, 0}.
std::array<double, 2> bootstrap_ci95(const std::vector<double>& values, std::uint64_t seed = 0, int resamples = 2000);

// Mean SSIM as skimage.metrics.structural_similarity(gaussian_weights=True, sigma=1.5,
// use_sample_covariance=False, data_range=255, channel_axis=-1): 11-tap Gaussian window, K1 0.01,
// K2 0.03, averaged over the interior (5-pixel border cropped) and the channels.
double ssim(const cv::Mat& a, const cv::Mat& b);
// 10 log10(255^2 / MSE) over all pixels and channels; +inf for identical images.
double psnr(const cv::Mat& a, const cv::Mat& b);

}  // namespace uniwm::planner
