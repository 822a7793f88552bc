#pragma once
// y = x W^T with W stored as BF16 [rows, cols], row-major (as mapped from a checkpoint), through
// oneDNN's BF16 matmul: x rounded to BF16 (to nearest even), products accumulated and written in
// F32. On a CPU with AVX-512 BF16 it runs about three times Eigen's F32 GEMM on the same threads
// (docs/PERFORMANCE.md); elsewhere oneDNN falls back to a slower implementation, never a wrong one.
#include <cstddef>
#include <cstdint>
#include <string>

#include "worldmodel/parameters.h"

namespace uniwm::worldmodel {

// y [T, rows] = bf16(x [T, cols]) W^T.
void bf16_matmul(const std::byte* w, Eigen::Index rows, Eigen::Index cols, const RowMatrix& x, RowMatrix& y);

// c [m, n] (+= when accumulating) = bf16(A) bf16(B) with F32 accumulation, A [m, k] and B [k, n]
// given row-major either as they are or as their transposes (a_transposed: `a` holds A^T
// [k, m]). Mixed-precision training's products: F32 master weights and gradients, BF16 compute.
void bf16_product(const float* a, bool a_transposed, const float* b, bool b_transposed, Eigen::Index m, Eigen::Index k, Eigen::Index n,
                  float* c, bool accumulate);

// n floats rounded to BF16 (nearest even) into out[0, n), with the CPU's instruction where it has it.
void round_block_to_bf16(const float* values, Eigen::Index n, std::uint16_t* out);

// The oneDNN implementation that bf16_matmul runs for this shape ("brg:avx512_core_bf16", ...).
std::string bf16_matmul_implementation(Eigen::Index t, Eigen::Index rows, Eigen::Index cols);

}  // namespace uniwm::worldmodel
