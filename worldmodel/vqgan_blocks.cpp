#include "worldmodel/vqgan_blocks.h"

#include <Eigen/Core>
#include <cmath>

#include "worldmodel/error.h"
#include "worldmodel/tensor_source.h"

namespace uniwm::worldmodel {

namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatrixMap = Eigen::Map<RowMatrix>;
using ConstMatrixMap = Eigen::Map<const RowMatrix>;

// Group statistics are summed in fixed chunks of rows, in order, so the result does not
// depend on the thread count.
constexpr int kStatChunks = 64;

}  // namespace

FeatureMap GroupNorm::forward(const FeatureMap& x, bool swish) const {
  const int c = x.channels;
  if (c % groups != 0 || static_cast<int>(weight.size()) != c)
    throw Error(name + ": " + std::to_string(c) + " channels do not match the norm's " + std::to_string(weight.size()));
  const int per_group = c / groups;
  const std::size_t pixels = x.pixels();
  std::vector<double> sums(static_cast<std::size_t>(kStatChunks) * groups * 2, 0.0);
#pragma omp parallel for schedule(static)
  for (int chunk = 0; chunk < kStatChunks; ++chunk) {
    const std::size_t begin = pixels * chunk / kStatChunks, end = pixels * (chunk + 1) / kStatChunks;
    double* s = &sums[static_cast<std::size_t>(chunk) * groups * 2];
    for (std::size_t p = begin; p < end; ++p) {
      const float* v = x.data.data() + p * c;
      for (int g = 0; g < groups; ++g) {
        double a = 0.0, b = 0.0;
        for (int i = 0; i < per_group; ++i) {
          const double f = v[g * per_group + i];
          a += f;
          b += f * f;
        }
        s[2 * g] += a;
        s[2 * g + 1] += b;
      }
    }
  }
  // Per channel: y = x * scale + shift.
  std::vector<float> scale(c), shift(c);
  const double count = static_cast<double>(pixels) * per_group;
  for (int g = 0; g < groups; ++g) {
    double a = 0.0, b = 0.0;
    for (int chunk = 0; chunk < kStatChunks; ++chunk) {
      a += sums[(static_cast<std::size_t>(chunk) * groups + g) * 2];
      b += sums[(static_cast<std::size_t>(chunk) * groups + g) * 2 + 1];
    }
    const double mean = a / count;
    const double var = std::max(0.0, b / count - mean * mean);
    const double rstd = 1.0 / std::sqrt(var + eps);
    for (int i = g * per_group; i < (g + 1) * per_group; ++i) {
      scale[i] = static_cast<float>(rstd * weight[i]);
      shift[i] = static_cast<float>(bias[i] - mean * rstd * weight[i]);
    }
  }
  FeatureMap y(x.height, x.width, c);
  const Eigen::Map<const Eigen::ArrayXf> sc(scale.data(), c), sh(shift.data(), c);
#pragma omp parallel for schedule(static)
  for (std::ptrdiff_t p = 0; p < static_cast<std::ptrdiff_t>(pixels); ++p) {
    const Eigen::Map<const Eigen::ArrayXf> in(x.data.data() + p * c, c);
    Eigen::Map<Eigen::ArrayXf> out(y.data.data() + p * c, c);
    out = in * sc + sh;
    if (swish) out = out / (1.0f + (-out).exp());
  }
  return y;
}

FeatureMap ResnetBlock::forward(const FeatureMap& x) const {
  FeatureMap h = conv1.forward(norm1.forward(x, true));
  h = norm2.forward(h, true);
  FeatureMap shortcut = nin_shortcut ? nin_shortcut->forward(x) : x;
  return conv2.forward_add(h, std::move(shortcut));
}

FeatureMap AttentionBlock::forward(const FeatureMap& x) const {
  const FeatureMap h = norm.forward(x, false);
  const FeatureMap q = this->q.forward(h), k = this->k.forward(h), v = this->v.forward(h);
  const Eigen::Index n = static_cast<Eigen::Index>(x.pixels()), c = x.channels;
  const ConstMatrixMap Q(q.data.data(), n, c), K(k.data.data(), n, c), V(v.data.data(), n, c);
  RowMatrix scores = (Q * K.transpose()) * (1.0f / std::sqrt(static_cast<float>(c)));
#pragma omp parallel for schedule(static)
  for (Eigen::Index i = 0; i < n; ++i) {
    auto row = scores.row(i).array();
    row = (row - row.maxCoeff()).exp();
    row /= row.sum();
  }
  FeatureMap attended(x.height, x.width, x.channels);
  MatrixMap(attended.data.data(), n, c).noalias() = scores * V;
  return proj_out.forward_add(attended, x);
}

FeatureMap upsample_nearest_2x(const FeatureMap& x) {
  FeatureMap y(x.height * 2, x.width * 2, x.channels);
  const std::size_t c = x.channels;
#pragma omp parallel for schedule(static)
  for (int yy = 0; yy < y.height; ++yy) {
    for (int xx = 0; xx < y.width; ++xx) std::copy_n(x.pixel(yy / 2, xx / 2), c, y.pixel(yy, xx));
  }
  return y;
}

std::vector<float> VqganWeights::read(const std::string& name, const std::vector<std::int64_t>& shape) const {
  return source_.read_f32(prefix_ + name, shape);
}

Conv2d VqganWeights::conv(const std::string& name, ConvGeometry g) const {
  auto weight = read(name + ".weight", {g.out_channels, g.in_channels, g.kernel, g.kernel});
  auto bias = read(name + ".bias", {g.out_channels});
  return Conv2d(prefix_ + name, g, std::move(weight), std::move(bias));
}

GroupNorm VqganWeights::group_norm(const std::string& name, int channels) const {
  if (channels % 32 != 0)
    throw Error(prefix_ + name + ": " + std::to_string(channels) + " channels is not a multiple of the 32 groups");
  GroupNorm n;
  n.name = prefix_ + name;
  n.weight = read(name + ".weight", {channels});
  n.bias = read(name + ".bias", {channels});
  return n;
}

ResnetBlock VqganWeights::resnet_block(const std::string& name, int in, int out) const {
  ResnetBlock b{group_norm(name + ".norm1", in), group_norm(name + ".norm2", out),
                conv(name + ".conv1", ConvGeometry::same(in, out, 3)), conv(name + ".conv2", ConvGeometry::same(out, out, 3)),
                std::nullopt};
  if (in != out) b.nin_shortcut = conv(name + ".nin_shortcut", ConvGeometry::same(in, out, 1));
  return b;
}

AttentionBlock VqganWeights::attention_block(const std::string& name, int c) const {
  return {group_norm(name + ".norm", c), conv(name + ".q", ConvGeometry::same(c, c, 1)),
          conv(name + ".k", ConvGeometry::same(c, c, 1)), conv(name + ".v", ConvGeometry::same(c, c, 1)),
          conv(name + ".proj_out", ConvGeometry::same(c, c, 1))};
}

}  // namespace uniwm::worldmodel
