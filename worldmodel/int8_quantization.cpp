#include "worldmodel/int8_quantization.h"

#include <algorithm>
#include <cmath>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

Int8Rows quantize_int8_rows(std::span<const float> w, std::int64_t rows, std::int64_t cols) {
  if (static_cast<std::int64_t>(w.size()) != rows * cols)
    throw Error("int8 quantisation: " + std::to_string(w.size()) + " values are not " + std::to_string(rows) + " x " + std::to_string(cols));
  Int8Rows q;
  q.values.resize(w.size());
  q.scales.resize(static_cast<std::size_t>(rows));
#pragma omp parallel for schedule(static)
  for (std::int64_t r = 0; r < rows; ++r) {
    const float* row = w.data() + r * cols;
    float largest = 0.0f;
    for (std::int64_t k = 0; k < cols; ++k) largest = std::max(largest, std::abs(row[k]));
    const float scale = largest > 0.0f ? largest / 127.0f : 1.0f;
    q.scales[static_cast<std::size_t>(r)] = scale;
    for (std::int64_t k = 0; k < cols; ++k)
      q.values[static_cast<std::size_t>(r * cols + k)] = std::clamp(std::nearbyint(row[k] / scale), -127.0f, 127.0f);
  }
  return q;
}

std::string int8_scale_name(const std::string& weight_name) { return weight_name + "_scale"; }

}  // namespace uniwm::worldmodel
