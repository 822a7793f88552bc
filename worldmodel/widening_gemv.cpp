// Written by hand: no packaged library multiplies F32 activations by BF16/F16 weights without
// first converting one side (oneDNN 2.6, Debian's, needs BF16 activations for its BF16 matmul
// and has no weight decompression), and decoding is bound by the weight bytes streamed.
#include "worldmodel/widening_gemv.h"

#include <immintrin.h>

#include <algorithm>
#include <cstdint>
#include <vector>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

#if defined(__AVX512F__)
// 16 stored elements at p (fewer under `mask`) as floats.
inline __m512 load_widened(DType dtype, const std::uint16_t* p, __mmask16 mask) {
  const __m256i raw = _mm256_maskz_loadu_epi16(mask, p);
  if (dtype == DType::BF16) return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(raw), 16));
  return _mm512_cvtph_ps(raw);
}

template <int T>
void rows_times_x(DType dtype, const std::uint16_t* w, Eigen::Index begin, Eigen::Index end, Eigen::Index cols, const float* x,
                  Eigen::Index x_stride, float* y, Eigen::Index y_stride) {
  const Eigen::Index full = cols / 16 * 16;
  const __mmask16 tail = static_cast<__mmask16>((1u << (cols - full)) - 1u);
  for (Eigen::Index r = begin; r < end; ++r) {
    const std::uint16_t* row = w + r * cols;
    __m512 acc[T];
    for (int t = 0; t < T; ++t) acc[t] = _mm512_setzero_ps();
    for (Eigen::Index k = 0; k < full; k += 16) {
      const __m512 wk = load_widened(dtype, row + k, 0xffff);
      for (int t = 0; t < T; ++t) acc[t] = _mm512_fmadd_ps(wk, _mm512_loadu_ps(x + t * x_stride + k), acc[t]);
    }
    if (tail) {
      const __m512 wk = load_widened(dtype, row + full, tail);
      for (int t = 0; t < T; ++t) acc[t] = _mm512_fmadd_ps(wk, _mm512_maskz_loadu_ps(tail, x + t * x_stride + full), acc[t]);
    }
    for (int t = 0; t < T; ++t) y[t * y_stride + r] = _mm512_reduce_add_ps(acc[t]);
  }
}
#else
template <int T>
void rows_times_x(DType dtype, const std::uint16_t* w, Eigen::Index begin, Eigen::Index end, Eigen::Index cols, const float* x,
                  Eigen::Index x_stride, float* y, Eigen::Index y_stride) {
  std::vector<float> row(static_cast<std::size_t>(cols));
  for (Eigen::Index r = begin; r < end; ++r) {
    convert_to_f32(dtype, {reinterpret_cast<const std::byte*>(w + r * cols), 2 * static_cast<std::size_t>(cols)}, row);
    for (int t = 0; t < T; ++t) {
      float s = 0;
      for (Eigen::Index k = 0; k < cols; ++k) s += row[k] * x[t * x_stride + k];
      y[t * y_stride + r] = s;
    }
  }
}
#endif

template <int T>
void multiply(DType dtype, const std::uint16_t* w, Eigen::Index rows, Eigen::Index cols, const RowMatrix& x, RowMatrix& y) {
  // Blocks of rows per thread: each row's bytes are read once, by one thread.
  constexpr Eigen::Index kRowsPerTask = 64;
#pragma omp parallel for schedule(static)
  for (Eigen::Index b = 0; b < rows; b += kRowsPerTask)
    rows_times_x<T>(dtype, w, b, std::min(rows, b + kRowsPerTask), cols, x.data(), x.cols(), y.data(), y.cols());
}

}  // namespace

void widening_gemv(DType dtype, const std::byte* w, Eigen::Index rows, Eigen::Index cols, const RowMatrix& x, RowMatrix& y) {
  if (dtype != DType::BF16 && dtype != DType::F16) throw Error("widening_gemv: weights must be BF16 or F16, not " + std::string(dtype_name(dtype)));
  if (x.cols() != cols) throw Error("widening_gemv: x has " + std::to_string(x.cols()) + " columns, the weights " + std::to_string(cols));
  y.resize(x.rows(), rows);
  const auto* w16 = reinterpret_cast<const std::uint16_t*>(w);
  switch (x.rows()) {
    case 1: return multiply<1>(dtype, w16, rows, cols, x, y);
    case 2: return multiply<2>(dtype, w16, rows, cols, x, y);
    case 3: return multiply<3>(dtype, w16, rows, cols, x, y);
    case 4: return multiply<4>(dtype, w16, rows, cols, x, y);
    default: throw Error("widening_gemv: " + std::to_string(x.rows()) + " rows of x, at most " + std::to_string(kWideningGemvMaxRows));
  }
}

}  // namespace uniwm::worldmodel
