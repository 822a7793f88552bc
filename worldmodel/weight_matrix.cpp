#include "worldmodel/weight_matrix.h"

#include <cstring>

#include "worldmodel/error.h"
#include "worldmodel/widening_gemv.h"

namespace uniwm::worldmodel {

WeightMatrix::WeightMatrix(ConstMatrixMap f32)
    : dtype_(DType::F32), data_(reinterpret_cast<const std::byte*>(f32.data())), rows_(f32.rows()), cols_(f32.cols()) {}

WeightMatrix::WeightMatrix(DType dtype, const std::byte* data, Eigen::Index rows, Eigen::Index cols)
    : dtype_(dtype), data_(data), rows_(rows), cols_(cols) {
  if (dtype != DType::F32 && dtype != DType::BF16 && dtype != DType::F16)
    throw Error("weight matrix: dtype " + std::string(dtype_name(dtype)) + " is not F32, BF16 or F16");
}

ConstMatrixMap WeightMatrix::f32() const {
  if (!is_f32()) throw Error("weight matrix: stored as " + std::string(dtype_name(dtype_)) + ", not F32");
  return ConstMatrixMap(reinterpret_cast<const float*>(data_), rows_, cols_);
}

void WeightMatrix::row_to(Eigen::Index row, float* out) const {
  const std::size_t bytes = dtype_size(dtype_) * static_cast<std::size_t>(cols_);
  const std::byte* src = data_ + bytes * static_cast<std::size_t>(row);
  if (is_f32()) {
    std::memcpy(out, src, bytes);  // mapped F32 may be unaligned
    return;
  }
  convert_to_f32(dtype_, {src, bytes}, {out, static_cast<std::size_t>(cols_)});
}

void WeightMatrix::widen_rows(Eigen::Index begin, Eigen::Index count, RowMatrix& block) const {
  block.resize(count, cols_);
#pragma omp parallel for schedule(static)
  for (Eigen::Index r = 0; r < count; ++r) row_to(begin + r, block.row(r).data());
}

void WeightMatrix::multiply_transposed(const RowMatrix& x, RowMatrix& y) const {
  if (is_f32()) {
    y.noalias() = x * f32().transpose();
    return;
  }
  if (x.rows() <= kWideningGemvMaxRows && x.rows() > 0) return widening_gemv(dtype_, data_, rows_, cols_, x, y);
  y.resize(x.rows(), rows_);
  RowMatrix block;
  for (Eigen::Index r = 0; r < rows_; r += kBlockRows) {
    const Eigen::Index n = std::min(kBlockRows, rows_ - r);
    widen_rows(r, n, block);
    y.middleCols(r, n).noalias() = x * block.transpose();
  }
}

void WeightMatrix::add_product(const RowMatrix& dy, RowMatrix& dx) const {
  if (is_f32()) {
    dx.noalias() += dy * f32();
    return;
  }
  RowMatrix block;
  for (Eigen::Index r = 0; r < rows_; r += kBlockRows) {
    const Eigen::Index n = std::min(kBlockRows, rows_ - r);
    widen_rows(r, n, block);
    dx.noalias() += dy.middleCols(r, n) * block;
  }
}

}  // namespace uniwm::worldmodel
