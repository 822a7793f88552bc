#pragma once
// A read-only weight matrix [rows = out features, cols = in features] in the dtype it is stored
// in: an F32 view (a model's own buffer or a mapped F32 tensor), or BF16/F16 elements, or int8
// elements with one F32 scale per row (weight-only quantisation: W[r] = q[r] * scale[r]),
// inside a memory-mapped checkpoint, widened to F32 a block of rows at a time while computing,
// so a 7B model's 14 GB of BF16 weights never become 28 GB of floats; a few rows of x (decoding)
// go through widening_gemv instead, which widens each element in registers as it streams by.
#include <cstddef>
#include <string>
#include <vector>

#include "worldmodel/dtype.h"
#include "worldmodel/parameters.h"

namespace uniwm::worldmodel {

// What a BF16-stored matrix computes in when many rows of x meet it (a prefill, training's
// forward): F32 (widened weights and Eigen's GEMM, the reference) or BF16 (oneDNN's BF16
// matmul, x rounded to BF16, F32 accumulation). Decoding streams the weights either way
// (widening_gemv, F32 x): it runs at the memory bandwidth, so BF16 or int8 dot products would
// only lose accuracy (docs/PERFORMANCE.md). Int8 matrices give BF16 blocks of dequantised rows
// to that matmul; F32 matrices (a model's own, trained in mixed precision) give their values
// rounded to BF16, in the forward and in both backward products; F16 matrices compute in F32.
enum class MatmulPrecision { F32, BF16 };
MatmulPrecision parse_matmul_precision(const std::string& name, const std::string& where);  // "f32" | "bf16"
std::string to_string(MatmulPrecision precision);
// The precision a request gets on this CPU: BF16 needs AVX-512 BF16 (cpu_runs_bf16); without it
// the products stay F32, with one warning on stderr, rather than running oneDNN's slow emulation.
MatmulPrecision runnable_precision(MatmulPrecision requested);

class WeightMatrix {
 public:
  WeightMatrix(ConstMatrixMap f32);  // NOLINT: implicit, an F32 matrix is a weight matrix
  // Elements of `dtype` (F32, BF16, F16, or I8 with row_scales[rows]), row-major, little-endian;
  // the memory (and the scales) must outlive it.
  WeightMatrix(DType dtype, const std::byte* data, Eigen::Index rows, Eigen::Index cols, const float* row_scales = nullptr);

  Eigen::Index rows() const { return rows_; }
  Eigen::Index cols() const { return cols_; }
  DType dtype() const { return dtype_; }
  MatmulPrecision precision() const { return precision_; }
  void set_precision(MatmulPrecision precision) { precision_ = runnable_precision(precision); }
  bool is_f32() const { return dtype_ == DType::F32; }
  ConstMatrixMap f32() const;  // throws unless F32

  // One row as floats into out[0, cols).
  void row_to(Eigen::Index row, float* out) const;
  // y = x W^T ([T, rows]).
  void multiply_transposed(const RowMatrix& x, RowMatrix& y) const;
  // dx += dy W (dy [T, rows], dx [T, cols]).
  void add_product(const RowMatrix& dy, RowMatrix& dx) const;
  // dw += dy^T x (dy [T, rows], x [T, cols], dw [rows, cols]): the weight gradient, in this
  // matrix's precision.
  void add_weight_gradient(const RowMatrix& dy, const RowMatrix& x, MatrixMap& dw) const;

  // Rows widened per block by the mapped paths (bounds the scratch at block x cols floats).
  static constexpr Eigen::Index kBlockRows = 512;

 private:
  // Rows [begin, begin + count) as F32 into `block` (resized).
  void widen_rows(Eigen::Index begin, Eigen::Index count, RowMatrix& block) const;
  // Rows [begin, begin + count) as BF16 into `block` (resized): the int8 path into oneDNN.
  void rows_as_bf16(Eigen::Index begin, Eigen::Index count, std::vector<std::byte>& block) const;
  DType dtype_;
  MatmulPrecision precision_ = MatmulPrecision::F32;
  const std::byte* data_;
  const float* scales_ = nullptr;  // I8 only
  Eigen::Index rows_, cols_;
};

}  // namespace uniwm::worldmodel
