#pragma once
// A read-only weight matrix [rows = out features, cols = in features] in the dtype it is stored
// in: an F32 view (a model's own buffer or a mapped F32 tensor), or BF16/F16 elements inside a
// memory-mapped checkpoint, widened to F32 a block of rows at a time while computing, so a 7B
// model's 14 GB of BF16 weights never become 28 GB of floats; a few rows of x (decoding) go
// through widening_gemv instead, which widens each element in registers as it streams by.
#include <cstddef>

#include "worldmodel/dtype.h"
#include "worldmodel/parameters.h"

namespace uniwm::worldmodel {

class WeightMatrix {
 public:
  WeightMatrix(ConstMatrixMap f32);  // NOLINT: implicit, an F32 matrix is a weight matrix
  // Elements of `dtype` (F32, BF16 or F16), row-major, little-endian; the memory must outlive it.
  WeightMatrix(DType dtype, const std::byte* data, Eigen::Index rows, Eigen::Index cols);

  Eigen::Index rows() const { return rows_; }
  Eigen::Index cols() const { return cols_; }
  DType dtype() const { return dtype_; }
  bool is_f32() const { return dtype_ == DType::F32; }
  ConstMatrixMap f32() const;  // throws unless F32

  // One row as floats into out[0, cols).
  void row_to(Eigen::Index row, float* out) const;
  // y = x W^T ([T, rows]).
  void multiply_transposed(const RowMatrix& x, RowMatrix& y) const;
  // dx += dy W (dy [T, rows], dx [T, cols]).
  void add_product(const RowMatrix& dy, RowMatrix& dx) const;

  // Rows widened per block by the mapped paths (bounds the scratch at block x cols floats).
  static constexpr Eigen::Index kBlockRows = 512;

 private:
  // Rows [begin, begin + count) as F32 into `block` (resized).
  void widen_rows(Eigen::Index begin, Eigen::Index count, RowMatrix& block) const;
  DType dtype_;
  const std::byte* data_;
  Eigen::Index rows_, cols_;
};

}  // namespace uniwm::worldmodel
