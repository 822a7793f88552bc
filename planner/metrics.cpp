#include "planner/metrics.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "worldmodel/error.h"

namespace uniwm::planner {

bool success(const Pose2& f, const Pose2& g, double threshold) { return std::hypot(f.x - g.x, f.y - g.y) <= threshold; }

namespace {

std::vector<Pose2> padded(const std::vector<Pose2>& v, std::size_t n) {
  if (v.empty()) throw Error("trajectory metrics: empty trajectory");
  std::vector<Pose2> out = v;
  out.resize(std::max(n, v.size()), v.back());
  return out;
}

struct Se2 {
  double c, s, x, y;
  static Se2 of(const Pose2& p) { return {std::cos(p.yaw), std::sin(p.yaw), p.x, p.y}; }
  Se2 inv() const { return {c, -s, -(c * x + s * y), -(-s * x + c * y)}; }
  Se2 operator*(const Se2& o) const { return {c * o.c - s * o.s, s * o.c + c * o.s, c * o.x - s * o.y + x, s * o.x + c * o.y + y}; }
};

void check_images(const cv::Mat& a, const cv::Mat& b) {
  if (a.empty() || b.empty()) throw Error("image metrics: empty image");
  if (a.size() != b.size() || a.channels() != b.channels())
    throw Error("image metrics: images differ in size or channels (" + std::to_string(a.cols) + "x" + std::to_string(a.rows) + "x" +
                std::to_string(a.channels()) + " vs " + std::to_string(b.cols) + "x" + std::to_string(b.rows) + "x" +
                std::to_string(b.channels()) + ")");
  if (a.depth() != CV_8U || b.depth() != CV_8U) throw Error("image metrics: images must be 8-bit");
}

}  // namespace

double ate(const std::vector<Pose2>& est, const std::vector<Pose2>& ref) {
  const std::size_t n = std::max(est.size(), ref.size());
  const auto e = padded(est, n), r = padded(ref, n);
  double sum = 0;
  for (std::size_t i = 0; i < n; ++i) sum += std::pow(e[i].x - r[i].x, 2) + std::pow(e[i].y - r[i].y, 2);
  return std::sqrt(sum / n);
}

Rpe rpe(const std::vector<Pose2>& est, const std::vector<Pose2>& ref) {
  const std::size_t n = std::max(est.size(), ref.size());
  const auto e = padded(est, n), r = padded(ref, n);
  if (n < 2) return {};
  double st = 0, sr = 0;
  for (std::size_t i = 0; i + 1 < n; ++i) {
    const Se2 q = Se2::of(r[i]).inv() * Se2::of(r[i + 1]);
    const Se2 p = Se2::of(e[i]).inv() * Se2::of(e[i + 1]);
    const Se2 err = q.inv() * p;
    st += err.x * err.x + err.y * err.y;
    sr += 2 * ((err.c - 1) * (err.c - 1) + err.s * err.s);  // |R - I|_F^2 for a 2x2 rotation
  }
  return {std::sqrt(st / (n - 1)), std::sqrt(sr / (n - 1))};
}

double ssim(const cv::Mat& a8, const cv::Mat& b8) {
  check_images(a8, b8);
  const int pad = 5;  // (win_size - 1) / 2 with win_size = 2 * int(3.5 * 1.5 + 0.5) + 1 = 11
  if (a8.rows <= 2 * pad || a8.cols <= 2 * pad) throw Error("SSIM: images must be larger than 11x11");
  const double C1 = std::pow(0.01 * 255, 2), C2 = std::pow(0.03 * 255, 2);
  std::vector<cv::Mat> ca, cb;
  cv::split(a8, ca);
  cv::split(b8, cb);
  double total = 0;
  for (std::size_t ch = 0; ch < ca.size(); ++ch) {
    cv::Mat x, y;
    ca[ch].convertTo(x, CV_64F);
    cb[ch].convertTo(y, CV_64F);
    auto blur = [](const cv::Mat& m) {
      cv::Mat out;
      cv::GaussianBlur(m, out, cv::Size(11, 11), 1.5, 1.5, cv::BORDER_REFLECT);
      return out;
    };
    const cv::Mat ux = blur(x), uy = blur(y), uxx = blur(x.mul(x)), uyy = blur(y.mul(y)), uxy = blur(x.mul(y));
    const cv::Mat vx = uxx - ux.mul(ux), vy = uyy - uy.mul(uy), vxy = uxy - ux.mul(uy);
    const cv::Mat num = (2 * ux.mul(uy) + C1).mul(2 * vxy + C2);
    const cv::Mat den = (ux.mul(ux) + uy.mul(uy) + C1).mul(vx + vy + C2);
    cv::Mat s;
    cv::divide(num, den, s);
    total += cv::mean(s(cv::Rect(pad, pad, s.cols - 2 * pad, s.rows - 2 * pad)))[0];
  }
  return total / static_cast<double>(ca.size());
}

double psnr(const cv::Mat& a, const cv::Mat& b) {
  check_images(a, b);
  cv::Mat d;
  cv::absdiff(a, b, d);
  d.convertTo(d, CV_64F);
  const cv::Scalar s = cv::sum(d.mul(d));
  double sse = 0;
  for (int c = 0; c < a.channels(); ++c) sse += s[c];
  const double mse = sse / (static_cast<double>(a.total()) * a.channels());
  if (mse == 0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(255.0 * 255.0 / mse);
}

std::array<double, 2> bootstrap_ci95(const std::vector<double>& values, std::uint64_t seed, int resamples) {
  if (values.empty() || resamples < 1) return {0, 0};
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<std::size_t> pick(0, values.size() - 1);
  std::vector<double> means(static_cast<std::size_t>(resamples));
  for (double& m : means) {
    double sum = 0;
    for (std::size_t i = 0; i < values.size(); ++i) sum += values[pick(rng)];
    m = sum / static_cast<double>(values.size());
  }
  std::sort(means.begin(), means.end());
  auto at = [&](double q) { return means[static_cast<std::size_t>(std::clamp(q * (resamples - 1), 0.0, resamples - 1.0))]; };
  return {at(0.025), at(0.975)};
}

}  // namespace uniwm::planner
