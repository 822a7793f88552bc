#include "worldmodel/weight_matrix.h"

#include <atomic>
#include <cstring>
#include <iostream>

#include "worldmodel/bf16_matmul.h"
#include "worldmodel/cpu_features.h"
#include "worldmodel/error.h"
#include "worldmodel/widening_gemv.h"

namespace uniwm::worldmodel {

MatmulPrecision parse_matmul_precision(const std::string& name, const std::string& where) {
  if (name == "f32") return MatmulPrecision::F32;
  if (name == "bf16") return MatmulPrecision::BF16;
  throw Error(where + ": matmul precision '" + name + "' is neither 'f32' nor 'bf16'");
}

std::string to_string(MatmulPrecision precision) { return precision == MatmulPrecision::BF16 ? "bf16" : "f32"; }

MatmulPrecision runnable_precision(MatmulPrecision requested) {
  if (requested != MatmulPrecision::BF16 || cpu_runs_bf16()) return requested;
  static std::atomic<bool> warned{false};
  if (!warned.exchange(true))
    std::cerr << "warning: matmul precision bf16 asked for, but this CPU (or ONEDNN_MAX_CPU_ISA) has no AVX-512 BF16; computing in f32\n";
  return MatmulPrecision::F32;
}

WeightMatrix::WeightMatrix(ConstMatrixMap f32)
    : dtype_(DType::F32), data_(reinterpret_cast<const std::byte*>(f32.data())), rows_(f32.rows()), cols_(f32.cols()) {}

WeightMatrix::WeightMatrix(DType dtype, const std::byte* data, Eigen::Index rows, Eigen::Index cols, const float* row_scales)
    : dtype_(dtype), data_(data), scales_(row_scales), rows_(rows), cols_(cols) {
  if (dtype != DType::F32 && dtype != DType::BF16 && dtype != DType::F16 && dtype != DType::I8)
    throw Error("weight matrix: dtype " + std::string(dtype_name(dtype)) + " is not F32, BF16, F16 or I8");
  if ((dtype == DType::I8) != (row_scales != nullptr)) throw Error("weight matrix: int8 elements need row scales, and only they");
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
  if (scales_) {
    const float s = scales_[row];
    for (Eigen::Index k = 0; k < cols_; ++k) out[k] *= s;
  }
}

void WeightMatrix::rows_as_bf16(Eigen::Index begin, Eigen::Index count, std::vector<std::byte>& block) const {
  block.resize(static_cast<std::size_t>(count * cols_) * 2);
  auto* out = reinterpret_cast<std::uint16_t*>(block.data());
#pragma omp parallel
  {
    std::vector<float> row(static_cast<std::size_t>(cols_));  // one per thread, not per row
#pragma omp for schedule(static)
    for (Eigen::Index r = 0; r < count; ++r) {
      row_to(begin + r, row.data());
      round_block_to_bf16(row.data(), cols_, out + r * cols_);
    }
  }
}

void WeightMatrix::widen_rows(Eigen::Index begin, Eigen::Index count, RowMatrix& block) const {
  block.resize(count, cols_);
#pragma omp parallel for schedule(static)
  for (Eigen::Index r = 0; r < count; ++r) row_to(begin + r, block.row(r).data());
}

namespace {
// Whether a product over `rows` rows of x runs in BF16: few rows (decoding) stay F32.
bool in_bf16(MatmulPrecision precision, Eigen::Index rows) { return precision == MatmulPrecision::BF16 && rows > kWideningGemvMaxRows; }
}  // namespace

void WeightMatrix::multiply_transposed(const RowMatrix& x, RowMatrix& y) const {
  if (is_f32()) {
    if (in_bf16(precision_, x.rows())) {
      if (x.cols() != cols_) throw Error("weight matrix: x has " + std::to_string(x.cols()) + " columns, the weights " + std::to_string(cols_));
      y.resize(x.rows(), rows_);
      return bf16_product(x.data(), false, f32().data(), true, x.rows(), cols_, rows_, y.data(), false);
    }
    y.noalias() = x * f32().transpose();
    return;
  }
  if (x.rows() <= kWideningGemvMaxRows && x.rows() > 0) return widening_gemv(dtype_, data_, scales_, rows_, cols_, x, y);
  if (precision_ == MatmulPrecision::BF16 && dtype_ == DType::BF16) return bf16_matmul(data_, rows_, cols_, x, y);
  y.resize(x.rows(), rows_);
  if (precision_ == MatmulPrecision::BF16 && dtype_ == DType::I8) {
    std::vector<std::byte> block;
    RowMatrix part;
    for (Eigen::Index r = 0; r < rows_; r += kBlockRows) {
      const Eigen::Index n = std::min(kBlockRows, rows_ - r);
      rows_as_bf16(r, n, block);
      bf16_matmul(block.data(), n, cols_, x, part);
      y.middleCols(r, n) = part;
    }
    return;
  }
  RowMatrix block;
  for (Eigen::Index r = 0; r < rows_; r += kBlockRows) {
    const Eigen::Index n = std::min(kBlockRows, rows_ - r);
    widen_rows(r, n, block);
    y.middleCols(r, n).noalias() = x * block.transpose();
  }
}

void WeightMatrix::add_product(const RowMatrix& dy, RowMatrix& dx) const {
  if (is_f32()) {
    if (in_bf16(precision_, dy.rows())) return bf16_product(dy.data(), false, f32().data(), false, dy.rows(), rows_, cols_, dx.data(), true);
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

void WeightMatrix::add_weight_gradient(const RowMatrix& dy, const RowMatrix& x, MatrixMap& dw) const {
  if (in_bf16(precision_, dy.rows())) return bf16_product(dy.data(), true, x.data(), false, rows_, dy.rows(), cols_, dw.data(), true);
  dw.noalias() += dy.transpose() * x;
}

}  // namespace uniwm::worldmodel
