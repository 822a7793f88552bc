// Written by hand: no packaged library multiplies F32 activations by BF16/F16 weights without
// first converting one side (oneDNN 2.6, Debian's, needs BF16 activations for its BF16 matmul
// and has no weight decompression), and decoding is bound by the weight bytes streamed.
#include "worldmodel/widening_gemv.h"

// GCC 12 warns that _mm512_reduce_add_ps reads the undefined half it asks for (a false positive).
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <immintrin.h>

#include <algorithm>
#include <cstdint>
#include <vector>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

#if defined(__AVX512F__)
inline __m512 widen(DType dtype, __m256i raw) {
  if (dtype == DType::BF16) return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(raw), 16));
  return _mm512_cvtph_ps(raw);
}

// Rows [begin, end) times the T rows of x, two weight rows at a time so each x load serves both.
template <int T>
void rows_times_x(DType dtype, const std::uint16_t* w, Eigen::Index begin, Eigen::Index end, Eigen::Index cols, const float* x,
                  Eigen::Index x_stride, float* y, Eigen::Index y_stride) {
  const Eigen::Index full = cols / 16 * 16;
  const __mmask16 tail = static_cast<__mmask16>((1u << (cols - full)) - 1u);
  Eigen::Index r = begin;
  for (; r + 1 < end; r += 2) {
    const std::uint16_t* row0 = w + r * cols;
    const std::uint16_t* row1 = row0 + cols;
    __m512 acc0[T], acc1[T];
    for (int t = 0; t < T; ++t) acc0[t] = acc1[t] = _mm512_setzero_ps();
    for (Eigen::Index k = 0; k < full; k += 16) {
      const __m512 w0 = widen(dtype, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(row0 + k)));
      const __m512 w1 = widen(dtype, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(row1 + k)));
      for (int t = 0; t < T; ++t) {
        const __m512 xk = _mm512_loadu_ps(x + t * x_stride + k);
        acc0[t] = _mm512_fmadd_ps(w0, xk, acc0[t]);
        acc1[t] = _mm512_fmadd_ps(w1, xk, acc1[t]);
      }
    }
    if (tail) {
      const __m512 w0 = widen(dtype, _mm256_maskz_loadu_epi16(tail, row0 + full));
      const __m512 w1 = widen(dtype, _mm256_maskz_loadu_epi16(tail, row1 + full));
      for (int t = 0; t < T; ++t) {
        const __m512 xk = _mm512_maskz_loadu_ps(tail, x + t * x_stride + full);
        acc0[t] = _mm512_fmadd_ps(w0, xk, acc0[t]);
        acc1[t] = _mm512_fmadd_ps(w1, xk, acc1[t]);
      }
    }
    for (int t = 0; t < T; ++t) {
      y[t * y_stride + r] = _mm512_reduce_add_ps(acc0[t]);
      y[t * y_stride + r + 1] = _mm512_reduce_add_ps(acc1[t]);
    }
  }
  for (; r < end; ++r) {  // an odd last row
    const std::uint16_t* row = w + r * cols;
    __m512 acc[T];
    for (int t = 0; t < T; ++t) acc[t] = _mm512_setzero_ps();
    for (Eigen::Index k = 0; k < full; k += 16) {
      const __m512 wk = widen(dtype, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(row + k)));
      for (int t = 0; t < T; ++t) acc[t] = _mm512_fmadd_ps(wk, _mm512_loadu_ps(x + t * x_stride + k), acc[t]);
    }
    if (tail) {
      const __m512 wk = widen(dtype, _mm256_maskz_loadu_epi16(tail, row + full));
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
