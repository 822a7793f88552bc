#include "worldmodel/dtype.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstring>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

std::size_t dtype_size(DType dtype) {
  switch (dtype) {
    case DType::F32: return 4;
    case DType::F16: return 2;
    case DType::BF16: return 2;
    case DType::I32: return 4;
    case DType::I64: return 8;
    case DType::U8: return 1;
    case DType::I8: return 1;
  }
  return 0;
}

std::string_view dtype_name(DType dtype) {
  switch (dtype) {
    case DType::F32: return "F32";
    case DType::F16: return "F16";
    case DType::BF16: return "BF16";
    case DType::I32: return "I32";
    case DType::I64: return "I64";
    case DType::U8: return "U8";
    case DType::I8: return "I8";
  }
  return "?";
}

std::optional<DType> parse_dtype(std::string_view name) {
  for (DType d : {DType::F32, DType::F16, DType::BF16, DType::I32, DType::I64, DType::U8, DType::I8}) {
    if (dtype_name(d) == name) return d;
  }
  return std::nullopt;
}

bool is_floating(DType dtype) {
  return dtype == DType::F32 || dtype == DType::F16 || dtype == DType::BF16;
}

void convert_to_f32(DType dtype, std::span<const std::byte> raw, std::span<float> out) {
  const std::size_t n = out.size();
  if (raw.size() != n * dtype_size(dtype)) throw Error("convert_to_f32: size mismatch");
  switch (dtype) {
    case DType::F32:
      std::memcpy(out.data(), raw.data(), raw.size());
      return;
    case DType::F16:
      for (std::size_t i = 0; i < n; ++i) {
        std::uint16_t bits;
        std::memcpy(&bits, raw.data() + 2 * i, 2);
        out[i] = static_cast<float>(Eigen::numext::bit_cast<Eigen::half>(bits));
      }
      return;
    case DType::BF16:
      // BF16 is the top half of an F32: widening is a shift (exact, NaN included), which the
      // compiler vectorises.
      for (std::size_t i = 0; i < n; ++i) {
        std::uint16_t bits;
        std::memcpy(&bits, raw.data() + 2 * i, 2);
        const std::uint32_t wide = static_cast<std::uint32_t>(bits) << 16;
        std::memcpy(&out[i], &wide, 4);
      }
      return;
    case DType::I8:
      for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<float>(static_cast<std::int8_t>(raw[i]));
      return;
    default:
      throw Error("convert_to_f32: dtype " + std::string(dtype_name(dtype)) + " is not floating point");
  }
}

std::vector<std::byte> convert_from_f32(DType dtype, std::span<const float> values) {
  std::vector<std::byte> raw(values.size() * dtype_size(dtype));
  switch (dtype) {
    case DType::F32:
      std::memcpy(raw.data(), values.data(), raw.size());
      break;
    case DType::F16:
      for (std::size_t i = 0; i < values.size(); ++i) {
        const auto bits = Eigen::numext::bit_cast<std::uint16_t>(Eigen::half(values[i]));
        std::memcpy(raw.data() + 2 * i, &bits, 2);
      }
      break;
    case DType::BF16:
      for (std::size_t i = 0; i < values.size(); ++i) {
        const auto bits = Eigen::numext::bit_cast<std::uint16_t>(Eigen::bfloat16(values[i]));
        std::memcpy(raw.data() + 2 * i, &bits, 2);
      }
      break;
    case DType::I8:
      for (std::size_t i = 0; i < values.size(); ++i)
        raw[i] = static_cast<std::byte>(static_cast<std::int8_t>(std::clamp(std::nearbyint(values[i]), -128.0f, 127.0f)));
      break;
    default:
      throw Error("convert_from_f32: dtype " + std::string(dtype_name(dtype)) + " is not floating point");
  }
  return raw;
}

}  // namespace uniwm::worldmodel
