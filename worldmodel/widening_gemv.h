#pragma once
// y = x W^T for a few rows of x (decoding: one token, or a handful) with W stored as BF16, F16
// or int8 with a scale per row: each weight element is widened to F32 in registers and used
// once, so the product streams the stored bytes (a half or a quarter of F32's) at the memory
// bandwidth, with F32 accumulation and x kept in F32. Larger x goes through WeightMatrix's widen-a-block-then-GEMM path.
#include <cstddef>

#include "worldmodel/dtype.h"
#include "worldmodel/parameters.h"

namespace uniwm::worldmodel {

// Rows of x this kernel takes; more go to the blocked GEMM.
inline constexpr Eigen::Index kWideningGemvMaxRows = 4;

// y [T, rows] = x [T, cols] W^T, W row-major [rows, cols] of `dtype` (BF16, F16, or I8 whose row r
// is W[r] / row_scales[r]; row_scales null otherwise), T <= kWideningGemvMaxRows.
void widening_gemv(DType dtype, const std::byte* w, const float* row_scales, Eigen::Index rows, Eigen::Index cols, const RowMatrix& x,
                   RowMatrix& y);

}  // namespace uniwm::worldmodel
