#include "planner/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "../test_util.h"
#include "worldmodel/error.h"

namespace uniwm::planner {
namespace {

cv::Mat smooth_noise(int w, int h, int seed) {
  cv::Mat m(h, w, CV_8UC3);
  cv::theRNG().state = static_cast<uint64>(seed);
  cv::randu(m, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::GaussianBlur(m, m, cv::Size(5, 5), 1.2);
  return m;
}

// Against scikit-image itself (tests/planner/image_metrics_reference.py) through the CLI.
TEST(ImageMetrics, MatchScikitImage) {
  test::TempDir dir;
  const cv::Mat a = smooth_noise(64, 48, 1);
  cv::Mat b = a.clone();
  cv::GaussianBlur(b, b, cv::Size(3, 3), 0.8);
  cv::Mat noise(b.size(), CV_8UC3);
  cv::randn(noise, cv::Scalar::all(0), cv::Scalar::all(6));
  b += noise;
  const std::vector<std::pair<cv::Mat, cv::Mat>> pairs = {{a, b}, {a, smooth_noise(64, 48, 2)}, {smooth_noise(20, 17, 3), smooth_noise(20, 17, 4)}};
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const auto pa = (dir / ("a" + std::to_string(k) + ".png")).string(), pb = (dir / ("b" + std::to_string(k) + ".png")).string();
    cv::imwrite(pa, pairs[k].first);
    cv::imwrite(pb, pairs[k].second);
    const auto ref = test::run_command(std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tests/planner/image_metrics_reference.py " + pa + " " + pb + " 2>&1");
    ASSERT_EQ(ref.exit_code, 0) << ref.out;
    const auto ours = test::run_command(std::string(UNIWM_CLI) + " metrics image " + pa + " " + pb + " 2>&1");
    ASSERT_EQ(ours.exit_code, 0) << ours.out;
    const auto r = nlohmann::json::parse(ref.out), o = nlohmann::json::parse(ours.out);
    EXPECT_NEAR(o["ssim"].get<double>(), r["ssim"].get<double>(), 1e-6) << k;
    EXPECT_NEAR(o["psnr"].get<double>(), r["psnr"].get<double>(), 1e-6) << k;
    EXPECT_NEAR(ssim(pairs[k].first, pairs[k].second), r["ssim"].get<double>(), 1e-6);
  }
}

TEST(ImageMetrics, IdentityAndBadInput) {
  const cv::Mat a = smooth_noise(32, 32, 5);
  EXPECT_NEAR(ssim(a, a), 1.0, 1e-12);
  EXPECT_TRUE(std::isinf(psnr(a, a)));
  cv::Mat b = a.clone();
  b.at<cv::Vec3b>(3, 3)[0] ^= 0x10;  // one value off by 16: MSE = 256 / (32 * 32 * 3)
  EXPECT_NEAR(psnr(a, b), 10 * std::log10(255.0 * 255.0 / (256.0 / 3072.0)), 1e-9);
  EXPECT_THROW_WITH(ssim(a, smooth_noise(32, 31, 1)), Error, "differ in size");
  EXPECT_THROW_WITH(psnr(a, cv::Mat(32, 32, CV_8UC1, cv::Scalar(0))), Error, "channels");
  EXPECT_THROW_WITH(ssim(smooth_noise(8, 8, 1), smooth_noise(8, 8, 2)), Error, "larger than 11x11");
}

TEST(NavigationMetrics, SrAteRpeByHand) {
  const std::vector<Pose2> ref = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}};
  EXPECT_EQ(ate(ref, ref), 0.0);
  EXPECT_EQ(rpe(ref, ref).translation, 0.0);
  // Shifted by (0, 1) everywhere: ATE 1, RPE 0 (the relative motions agree).
  std::vector<Pose2> shifted = ref;
  for (auto& p : shifted) p.y += 1;
  EXPECT_NEAR(ate(shifted, ref), 1.0, 1e-12);
  EXPECT_NEAR(rpe(shifted, ref).translation, 0.0, 1e-12);
  // Each step 0.5 long instead of 1: translation error 0.5 per pair.
  const std::vector<Pose2> slow = {{0, 0, 0}, {0.5, 0, 0}, {1, 0, 0}, {1.5, 0, 0}};
  EXPECT_NEAR(rpe(slow, ref).translation, 0.5, 1e-12);
  EXPECT_NEAR(ate(slow, ref), std::sqrt((0 + 0.25 + 1 + 2.25) / 4), 1e-12);
  // A 90 degree turn error: |R - I|_F = 2 for every pair.
  std::vector<Pose2> turned = ref;
  for (std::size_t i = 1; i < turned.size(); ++i) turned[i].yaw = M_PI / 2 * static_cast<double>(i);
  EXPECT_NEAR(rpe(turned, ref).rotation, 2.0, 1e-9);
  // A robot that stopped early is padded with its last pose.
  const std::vector<Pose2> stopped = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_NEAR(ate(stopped, ref), std::sqrt((1.0 + 4.0) / 4), 1e-12);
  EXPECT_TRUE(success({2.9, 0.1, 0}, ref.back(), 0.25));
  EXPECT_FALSE(success({2.5, 0, 0}, ref.back(), 0.25));
  EXPECT_THROW_WITH(ate({}, ref), Error, "empty");
}

}  // namespace
}  // namespace uniwm::planner
