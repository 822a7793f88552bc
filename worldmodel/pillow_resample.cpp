// Hand-written: Pillow's resampling (see pillow_resample.h for why no library serves).
#include "worldmodel/pillow_resample.h"

#include <cmath>
#include <cstdint>
#include <vector>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

namespace {

// Pillow keeps 22 fractional bits so that 8-bit values times coefficients fit in 32 bits.
constexpr int kPrecisionBits = 32 - 8 - 2;

double bilinear(double x) {
  x = std::fabs(x);
  return x < 1.0 ? 1.0 - x : 0.0;
}

double bicubic(double x) {
  constexpr double a = -0.5;
  x = std::fabs(x);
  if (x < 1.0) return ((a + 2.0) * x - (a + 3.0)) * x * x + 1;
  if (x < 2.0) return (((x - 5) * x + 8) * x - 4) * a;
  return 0.0;
}

double sinc(double x) {
  if (x == 0.0) return 1.0;
  x *= M_PI;
  return std::sin(x) / x;
}

double lanczos(double x) { return (-3.0 <= x && x < 3.0) ? sinc(x) * sinc(x / 3) : 0.0; }

struct Filter {
  double (*weight)(double);
  double support;
};

Filter filter_of(PillowFilter f) {
  switch (f) {
    case PillowFilter::Bilinear: return {bilinear, 1.0};
    case PillowFilter::Bicubic: return {bicubic, 2.0};
    case PillowFilter::Lanczos: return {lanczos, 3.0};
  }
  return {lanczos, 3.0};
}

// For each output position: the first input index, the tap count and fixed-point weights.
struct Taps {
  int size = 0;  // coefficients per output position
  std::vector<int> first, count;
  std::vector<std::int32_t> weights;  // [out][size]
};

Taps precompute(int in_size, int out_size, const Filter& filter) {
  const double scale = static_cast<double>(in_size) / out_size;
  const double filter_scale = scale < 1.0 ? 1.0 : scale;
  const double support = filter.support * filter_scale;
  Taps t;
  t.size = static_cast<int>(std::ceil(support)) * 2 + 1;
  t.first.resize(out_size);
  t.count.resize(out_size);
  t.weights.assign(static_cast<std::size_t>(out_size) * t.size, 0);
  std::vector<double> k(t.size);
  for (int xx = 0; xx < out_size; ++xx) {
    const double center = (xx + 0.5) * scale;
    int xmin = static_cast<int>(center - support + 0.5);  // truncation, as Pillow's cast
    if (xmin < 0) xmin = 0;
    int xmax = static_cast<int>(center + support + 0.5);
    if (xmax > in_size) xmax = in_size;
    xmax -= xmin;
    double total = 0.0;
    for (int x = 0; x < xmax; ++x) {
      k[x] = filter.weight((x + xmin - center + 0.5) / filter_scale);
      total += k[x];
    }
    for (int x = 0; x < xmax; ++x) {
      const double w = total != 0.0 ? k[x] / total : k[x];
      const double fixed = w * (1 << kPrecisionBits);
      t.weights[static_cast<std::size_t>(xx) * t.size + x] = static_cast<std::int32_t>(w < 0 ? -0.5 + fixed : 0.5 + fixed);
    }
    t.first[xx] = xmin;
    t.count[xx] = xmax;
  }
  return t;
}

std::uint8_t clip8(std::int32_t sum) {
  const std::int32_t v = sum >> kPrecisionBits;  // arithmetic shift: floor
  return static_cast<std::uint8_t>(v < 0 ? 0 : v > 255 ? 255 : v);
}

// One pass along x (rows stay) of `rows` rows starting at `row0`.
cv::Mat resample_horizontal(const cv::Mat& in, int row0, int rows, const Taps& t, int out_width) {
  const int ch = in.channels();
  cv::Mat out(rows, out_width, in.type());
  for (int y = 0; y < rows; ++y) {
    const std::uint8_t* src = in.ptr<std::uint8_t>(row0 + y);
    std::uint8_t* dst = out.ptr<std::uint8_t>(y);
    for (int xx = 0; xx < out_width; ++xx) {
      const std::int32_t* w = &t.weights[static_cast<std::size_t>(xx) * t.size];
      for (int c = 0; c < ch; ++c) {
        std::int32_t sum = 1 << (kPrecisionBits - 1);
        for (int x = 0; x < t.count[xx]; ++x) sum += src[(x + t.first[xx]) * ch + c] * w[x];
        dst[xx * ch + c] = clip8(sum);
      }
    }
  }
  return out;
}

// One pass along y; `row_shift` is the first input row `in` holds.
cv::Mat resample_vertical(const cv::Mat& in, int row_shift, const Taps& t, int out_height) {
  const int ch = in.channels();
  const int width = in.cols * ch;
  cv::Mat out(out_height, in.cols, in.type());
  std::vector<std::int32_t> sum(width);
  for (int yy = 0; yy < out_height; ++yy) {
    const std::int32_t* w = &t.weights[static_cast<std::size_t>(yy) * t.size];
    std::fill(sum.begin(), sum.end(), 1 << (kPrecisionBits - 1));
    for (int y = 0; y < t.count[yy]; ++y) {
      const std::uint8_t* src = in.ptr<std::uint8_t>(t.first[yy] - row_shift + y);
      for (int i = 0; i < width; ++i) sum[i] += src[i] * w[y];
    }
    std::uint8_t* dst = out.ptr<std::uint8_t>(yy);
    for (int i = 0; i < width; ++i) dst[i] = clip8(sum[i]);
  }
  return out;
}

}  // namespace

PillowFilter pillow_filter_from_code(int code, const std::string& where) {
  switch (code) {
    case 1: return PillowFilter::Lanczos;
    case 2: return PillowFilter::Bilinear;
    case 3: return PillowFilter::Bicubic;
    default:
      throw Error(where + ": resample " + std::to_string(code) +
                  " is not supported (1 LANCZOS, 2 BILINEAR, 3 BICUBIC)");
  }
}

cv::Mat pillow_resize(const cv::Mat& image, int width, int height, PillowFilter filter) {
  if (image.empty() || image.depth() != CV_8U || image.channels() > 4)
    throw Error("pillow_resize: needs a non-empty 8-bit image of 1 to 4 channels");
  if (width <= 0 || height <= 0)
    throw Error("pillow_resize: target size " + std::to_string(width) + "x" + std::to_string(height) + " is not positive");
  const cv::Mat in = image.isContinuous() ? image : image.clone();
  if (in.cols == width && in.rows == height) return in.clone();
  const Filter f = filter_of(filter);
  const Taps horizontal = precompute(in.cols, width, f);
  const Taps vertical = precompute(in.rows, height, f);
  // Only the rows the vertical pass reads are resampled horizontally, as in Pillow.
  const int first_row = vertical.first.front();
  const int last_row = vertical.first.back() + vertical.count.back();
  cv::Mat current = in;
  int row_shift = 0;
  if (in.cols != width) {
    current = resample_horizontal(in, first_row, last_row - first_row, horizontal, width);
    row_shift = first_row;
  }
  if (in.rows != height) current = resample_vertical(current, row_shift, vertical, height);
  return current;
}

}  // namespace uniwm::worldmodel
