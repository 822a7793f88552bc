#pragma once
// Element types of stored tensors and their conversion to float (F16/BF16 via Eigen's types).
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string_view>
#include <vector>

namespace uniwm::worldmodel {

enum class DType { F32, F16, BF16, I32, I64, U8, I8 };

std::size_t dtype_size(DType dtype);
std::string_view dtype_name(DType dtype);  // safetensors spelling: "F32", "BF16", ...
std::optional<DType> parse_dtype(std::string_view name);
bool is_floating(DType dtype);

// Converts raw little-endian elements of a floating dtype, or I8 (exact), to float.
void convert_to_f32(DType dtype, std::span<const std::byte> raw, std::span<float> out);
// Encodes floats as a floating dtype (round to nearest even for F16/BF16), or as I8 (rounded to
// nearest, saturated to [-128, 127]: for values already quantised).
std::vector<std::byte> convert_from_f32(DType dtype, std::span<const float> values);

}  // namespace uniwm::worldmodel
