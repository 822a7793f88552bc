#pragma once
// Weight-only int8 quantisation with one scale per output row (symmetric): scale[r] =
// max_k |W[r, k]| / 127 (1 for an all-zero row) and q[r, k] = round(W[r, k] / scale[r]), so that
// |q| <= 127 and every row keeps its own range. A quantised matrix NAME (I8) is stored beside its
// scales NAME_scale (F32 [rows]), the compressed-tensors spelling of per-channel weight scales.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace uniwm::worldmodel {

struct Int8Rows {
  std::vector<float> values;  // the integers q, as floats (exact)
  std::vector<float> scales;  // one per row
};

Int8Rows quantize_int8_rows(std::span<const float> w, std::int64_t rows, std::int64_t cols);

// "model.layers.0.mlp.up_proj.weight" -> "model.layers.0.mlp.up_proj.weight_scale".
std::string int8_scale_name(const std::string& weight_name);

}  // namespace uniwm::worldmodel
