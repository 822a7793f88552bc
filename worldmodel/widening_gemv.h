#pragma once
// y = x W^T for a few rows of x (decoding: one token, or a handful) with W stored as BF16 or
// F16: each weight element is widened to F32 in registers and used once, so the product
// streams the stored bytes (half of F32's) at the memory bandwidth, with F32 accumulation and
// x kept in F32. Larger x goes through WeightMatrix's widen-a-block-then-GEMM path.
#include <cstddef>

#include "worldmodel/dtype.h"
#include "worldmodel/parameters.h"

namespace uniwm::worldmodel {

// Rows of x this kernel takes; more go to the blocked GEMM.
inline constexpr Eigen::Index kWideningGemvMaxRows = 4;

// y [T, rows] = x [T, cols] W^T, W row-major [rows, cols] of `dtype` (BF16 or F16), T <= kWideningGemvMaxRows.
void widening_gemv(DType dtype, const std::byte* w, Eigen::Index rows, Eigen::Index cols, const RowMatrix& x, RowMatrix& y);

}  // namespace uniwm::worldmodel
