// Written by hand: no packaged library multiplies F32 activations by BF16/F16/int8 weights
// without first converting one side (oneDNN 2.6, Debian's, needs BF16 activations for its BF16
// matmul and has no weight decompression), and decoding is bound by the weight bytes streamed.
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

#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__)
// Sixteen stored elements widened to F32 lanes: full loads, and masked loads for a row's tail.
struct Bf16Elements {
  using Element = std::uint16_t;
  static __m512 load(const Element* p) { return widen(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))); }
  static __m512 load(__mmask16 m, const Element* p) { return widen(_mm256_maskz_loadu_epi16(m, p)); }
  static __m512 widen(__m256i raw) { return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(raw), 16)); }
};
struct F16Elements {
  using Element = std::uint16_t;
  static __m512 load(const Element* p) { return _mm512_cvtph_ps(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))); }
  static __m512 load(__mmask16 m, const Element* p) { return _mm512_cvtph_ps(_mm256_maskz_loadu_epi16(m, p)); }
};
struct I8Elements {
  using Element = std::int8_t;
  static __m512 load(const Element* p) { return widen(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))); }
  static __m512 load(__mmask16 m, const Element* p) { return widen(_mm_maskz_loadu_epi8(m, p)); }
  static __m512 widen(__m128i raw) { return _mm512_cvtepi32_ps(_mm512_cvtepi8_epi32(raw)); }
};

// Rows [begin, end) times the T rows of x, two weight rows at a time so each x load serves both;
// each row's sum times its scale (int8) or as it is (scales null).
template <int T, class E>
void rows_times_x(const typename E::Element* w, const float* scales, Eigen::Index begin, Eigen::Index end, Eigen::Index cols,
                  const float* x, Eigen::Index x_stride, float* y, Eigen::Index y_stride) {
  const Eigen::Index full = cols / 16 * 16;
  const __mmask16 tail = static_cast<__mmask16>((1u << (cols - full)) - 1u);
  auto put = [&](int t, Eigen::Index r, __m512 acc) { y[t * y_stride + r] = _mm512_reduce_add_ps(acc) * (scales ? scales[r] : 1.0f); };
  Eigen::Index r = begin;
  for (; r + 1 < end; r += 2) {
    const auto* row0 = w + r * cols;
    const auto* row1 = row0 + cols;
    __m512 acc0[T], acc1[T];
    for (int t = 0; t < T; ++t) acc0[t] = acc1[t] = _mm512_setzero_ps();
    for (Eigen::Index k = 0; k < full; k += 16) {
      // The next pair's bytes, fetched ahead: a row is only a page or two, on which the
      // hardware's prefetchers would restart (see low_precision_gemv.cpp).
      if (k % (64 / sizeof(typename E::Element)) == 0) {
        const char* next = reinterpret_cast<const char*>(row0 + 2 * cols) + 2 * k * sizeof(typename E::Element);
        _mm_prefetch(next, _MM_HINT_T0);
        _mm_prefetch(next + 64, _MM_HINT_T0);
      }
      const __m512 w0 = E::load(row0 + k), w1 = E::load(row1 + k);
      for (int t = 0; t < T; ++t) {
        const __m512 xk = _mm512_loadu_ps(x + t * x_stride + k);
        acc0[t] = _mm512_fmadd_ps(w0, xk, acc0[t]);
        acc1[t] = _mm512_fmadd_ps(w1, xk, acc1[t]);
      }
    }
    if (tail) {
      const __m512 w0 = E::load(tail, row0 + full), w1 = E::load(tail, row1 + full);
      for (int t = 0; t < T; ++t) {
        const __m512 xk = _mm512_maskz_loadu_ps(tail, x + t * x_stride + full);
        acc0[t] = _mm512_fmadd_ps(w0, xk, acc0[t]);
        acc1[t] = _mm512_fmadd_ps(w1, xk, acc1[t]);
      }
    }
    for (int t = 0; t < T; ++t) put(t, r, acc0[t]), put(t, r + 1, acc1[t]);
  }
  for (; r < end; ++r) {  // an odd last row
    const auto* row = w + r * cols;
    __m512 acc[T];
    for (int t = 0; t < T; ++t) acc[t] = _mm512_setzero_ps();
    for (Eigen::Index k = 0; k < full; k += 16) {
      const __m512 wk = E::load(row + k);
      for (int t = 0; t < T; ++t) acc[t] = _mm512_fmadd_ps(wk, _mm512_loadu_ps(x + t * x_stride + k), acc[t]);
    }
    if (tail) {
      const __m512 wk = E::load(tail, row + full);
      for (int t = 0; t < T; ++t) acc[t] = _mm512_fmadd_ps(wk, _mm512_maskz_loadu_ps(tail, x + t * x_stride + full), acc[t]);
    }
    for (int t = 0; t < T; ++t) put(t, r, acc[t]);
  }
}

template <int T>
void rows_times_x(DType dtype, const std::byte* w, const float* scales, Eigen::Index begin, Eigen::Index end, Eigen::Index cols,
                  const float* x, Eigen::Index x_stride, float* y, Eigen::Index y_stride) {
  switch (dtype) {
    case DType::BF16:
      return rows_times_x<T, Bf16Elements>(reinterpret_cast<const std::uint16_t*>(w), scales, begin, end, cols, x, x_stride, y, y_stride);
    case DType::F16:
      return rows_times_x<T, F16Elements>(reinterpret_cast<const std::uint16_t*>(w), scales, begin, end, cols, x, x_stride, y, y_stride);
    default:
      return rows_times_x<T, I8Elements>(reinterpret_cast<const std::int8_t*>(w), scales, begin, end, cols, x, x_stride, y, y_stride);
  }
}
#else
template <int T>
void rows_times_x(DType dtype, const std::byte* w, const float* scales, Eigen::Index begin, Eigen::Index end, Eigen::Index cols,
                  const float* x, Eigen::Index x_stride, float* y, Eigen::Index y_stride) {
  const std::size_t row_bytes = dtype_size(dtype) * static_cast<std::size_t>(cols);
  std::vector<float> row(static_cast<std::size_t>(cols));
  for (Eigen::Index r = begin; r < end; ++r) {
    convert_to_f32(dtype, {w + r * row_bytes, row_bytes}, row);
    for (int t = 0; t < T; ++t) {
      float s = 0;
      for (Eigen::Index k = 0; k < cols; ++k) s += row[k] * x[t * x_stride + k];
      y[t * y_stride + r] = s * (scales ? scales[r] : 1.0f);
    }
  }
}
#endif

template <int T>
void multiply(DType dtype, const std::byte* w, const float* scales, Eigen::Index rows, Eigen::Index cols, const RowMatrix& x, RowMatrix& y) {
  // Blocks of rows per thread: each row's bytes are read once, by one thread.
  constexpr Eigen::Index kRowsPerTask = 64;
#pragma omp parallel for schedule(static)
  for (Eigen::Index b = 0; b < rows; b += kRowsPerTask)
    rows_times_x<T>(dtype, w, scales, b, std::min(rows, b + kRowsPerTask), cols, x.data(), x.cols(), y.data(), y.cols());
}

}  // namespace

void widening_gemv(DType dtype, const std::byte* w, const float* row_scales, Eigen::Index rows, Eigen::Index cols, const RowMatrix& x,
                   RowMatrix& y) {
  if (dtype != DType::BF16 && dtype != DType::F16 && dtype != DType::I8)
    throw Error("widening_gemv: weights must be BF16, F16 or I8, not " + std::string(dtype_name(dtype)));
  if ((dtype == DType::I8) != (row_scales != nullptr)) throw Error("widening_gemv: int8 weights need their row scales, and only they");
  if (x.cols() != cols) throw Error("widening_gemv: x has " + std::to_string(x.cols()) + " columns, the weights " + std::to_string(cols));
  y.resize(x.rows(), rows);
  switch (x.rows()) {
    case 1: return multiply<1>(dtype, w, row_scales, rows, cols, x, y);
    case 2: return multiply<2>(dtype, w, row_scales, rows, cols, x, y);
    case 3: return multiply<3>(dtype, w, row_scales, rows, cols, x, y);
    case 4: return multiply<4>(dtype, w, row_scales, rows, cols, x, y);
    default: throw Error("widening_gemv: " + std::to_string(x.rows()) + " rows of x, at most " + std::to_string(kWideningGemvMaxRows));
  }
}

}  // namespace uniwm::worldmodel
