// Written by hand: no packaged library runs attention over this cache layout. The cache is
// [position, kv_heads * head_dim], so a head's keys lie 16 KB apart at 7B's width; walking one
// head at a time (as the prompt's blocked products do) reads half a KB per page and leaves the
// hardware prefetchers idle. A decoded token instead reads every cache row once, whole and in
// order, for all heads at a time; the scores, softmax and weighted values run in fixed chunks
// of positions, summed in chunk order, so the arithmetic does not depend on the thread count.
#include "worldmodel/decode_attention.h"

#include <cmath>
#include <vector>

namespace uniwm::worldmodel {

namespace {

constexpr int kChunkRows = 64;  // positions per chunk: the partial sums of one chunk are a few tens of KB

using ConstVectorMap = Eigen::Map<const Eigen::VectorXf>;

}  // namespace

void decode_attention(const float* q, const RowMatrix& k, const RowMatrix& v, int keys, const RowMatrix* memory_k,
                      const RowMatrix* memory_v, int heads, int kv_heads, float* out) {
  const int kv_dim = static_cast<int>(k.cols());
  const int d = kv_dim / kv_heads, group = heads / kv_heads, width = heads * d;
  const int memory_rows = memory_k ? static_cast<int>(memory_k->rows()) : 0;
  const int total = memory_rows + keys;
  const int chunks = (total + kChunkRows - 1) / kChunkRows;
  const float scale = 1.0f / std::sqrt(static_cast<float>(d));
  // Memory rows come first, then the cache's.
  auto key_row = [&](int j) { return j < memory_rows ? memory_k->row(j).data() : k.row(j - memory_rows).data(); };
  auto value_row = [&](int j) { return j < memory_rows ? memory_v->row(j).data() : v.row(j - memory_rows).data(); };

  thread_local std::vector<float> scores, partial;  // [heads][total], [chunks][width]
  scores.resize(static_cast<std::size_t>(heads) * total);
  partial.resize(static_cast<std::size_t>(chunks) * width);
  float* const p = scores.data();
  float* const sums = partial.data();

#pragma omp parallel
  {
#pragma omp for schedule(static)
    for (int c = 0; c < chunks; ++c)
      for (int j = c * kChunkRows; j < std::min(total, (c + 1) * kChunkRows); ++j) {
        const float* row = key_row(j);
        for (int h = 0; h < heads; ++h)
          p[static_cast<std::size_t>(h) * total + j] = ConstVectorMap(q + h * d, d).dot(ConstVectorMap(row + (h / group) * d, d)) * scale;
      }
#pragma omp for schedule(static)
    for (int h = 0; h < heads; ++h) {
      Eigen::Map<Eigen::ArrayXf> s(p + static_cast<std::size_t>(h) * total, total);
      const float m = s.maxCoeff();
      s = (s - m).exp();
      s *= 1.0f / s.sum();
    }
#pragma omp for schedule(static)
    for (int c = 0; c < chunks; ++c) {
      Eigen::Map<Eigen::VectorXf> acc(sums + static_cast<std::size_t>(c) * width, width);
      acc.setZero();
      for (int j = c * kChunkRows; j < std::min(total, (c + 1) * kChunkRows); ++j) {
        const float* row = value_row(j);
        for (int h = 0; h < heads; ++h)
          acc.segment(h * d, d) += p[static_cast<std::size_t>(h) * total + j] * ConstVectorMap(row + (h / group) * d, d);
      }
    }
#pragma omp for schedule(static)
    for (int col = 0; col < width; col += 16) {
      const int n = std::min(16, width - col);
      Eigen::Map<Eigen::VectorXf> o(out + col, n);
      o = ConstVectorMap(sums + col, n);
      for (int c = 1; c < chunks; ++c) o += ConstVectorMap(sums + static_cast<std::size_t>(c) * width + col, n);
    }
  }
}

}  // namespace uniwm::worldmodel
