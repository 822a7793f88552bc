// WeightMatrix's products over stored BF16/F16 elements (the decode kernel for a few rows of x,
// the blocked GEMM or oneDNN's BF16 matmul for more) against a double-precision product of the same widened values,
// on shapes that are not multiples of the vector width.
#include "worldmodel/weight_matrix.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cstdlib>
#include <random>

#include "../test_util.h"
#include "worldmodel/cpu_features.h"
#include "worldmodel/error.h"
#include "worldmodel/int8_quantization.h"

namespace uniwm::worldmodel {
namespace {

struct Stored {
  Stored(DType dtype, int rows, int cols, unsigned seed) : rows(rows), cols(cols) {
    std::mt19937 rng(seed);
    std::normal_distribution<float> n(0.0f, 1.0f);
    std::vector<float> values(static_cast<std::size_t>(rows) * cols);
    for (float& v : values) v = n(rng);
    bytes = convert_from_f32(dtype, values);
    widened.resize(values.size());
    convert_to_f32(dtype, bytes, widened);
  }
  int rows, cols;
  std::vector<std::byte> bytes;
  std::vector<float> widened;
};

TEST(WeightMatrix, StoredBf16AndF16ProductsMatchADirectProductOnOddShapes) {
  std::mt19937 rng(5);
  std::normal_distribution<float> n(0.0f, 1.0f);
  for (DType dtype : {DType::BF16, DType::F16})
    for (auto [rows, cols] : {std::pair{37, 29}, std::pair{130, 16}, std::pair{3, 1}, std::pair{65, 100}, std::pair{1, 47}}) {
      const Stored s(dtype, rows, cols, static_cast<unsigned>(rows * 131 + cols));
      const WeightMatrix w(dtype, s.bytes.data(), rows, cols);
      for (int T : {1, 2, 3, 4, 5, 9}) {  // the decode kernel up to 4 rows, the blocked GEMM beyond
        RowMatrix x(T, cols), y;
        for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = n(rng);
        w.multiply_transposed(x, y);
        ASSERT_EQ(y.rows(), T);
        ASSERT_EQ(y.cols(), rows);
        for (int t = 0; t < T; ++t)
          for (int r = 0; r < rows; ++r) {
            double want = 0, scale = 0;
            for (int k = 0; k < cols; ++k) {
              want += double(x(t, k)) * s.widened[static_cast<std::size_t>(r) * cols + k];
              scale += std::abs(double(x(t, k)) * s.widened[static_cast<std::size_t>(r) * cols + k]);
            }
            EXPECT_NEAR(y(t, r), want, 1e-6 * scale + 1e-6)
                << dtype_name(dtype) << " " << rows << "x" << cols << " T " << T << " at (" << t << ", " << r << ")";
          }
      }
    }
}

// With BF16 precision a prompt's rows go through oneDNN's BF16 matmul: x rounded to BF16, the
// products accumulated in F32, so the result is the double product of the rounded x and the
// stored weights to F32 accuracy. A few rows still stream (the decode kernel, F32 x), and F16
// storage ignores the setting.
TEST(WeightMatrix, Bf16PrecisionMatchesTheProductOfTheRoundedInputs) {
  if (!cpu_runs_bf16()) GTEST_SKIP() << "no AVX-512 BF16 here (or ONEDNN_MAX_CPU_ISA caps it): bf16 falls back to f32";
  std::mt19937 rng(9);
  std::normal_distribution<float> n(0.0f, 1.0f);
  for (auto [rows, cols] : {std::pair{37, 29}, std::pair{130, 16}, std::pair{65, 100}, std::pair{513, 67}}) {
    const Stored s(DType::BF16, rows, cols, static_cast<unsigned>(rows * 7 + cols));
    WeightMatrix w(DType::BF16, s.bytes.data(), rows, cols);
    w.set_precision(MatmulPrecision::BF16);
    for (int T : {2, 5, 9, 33}) {
      RowMatrix x(T, cols), y, reference;
      for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = n(rng);
      w.multiply_transposed(x, y);
      WeightMatrix(DType::BF16, s.bytes.data(), rows, cols).multiply_transposed(x, reference);
      const std::vector<std::byte> xb = convert_from_f32(DType::BF16, std::span<const float>(x.data(), x.size()));
      std::vector<float> rounded(x.size());
      convert_to_f32(DType::BF16, xb, rounded);
      double worst_rounding_effect = 0;
      for (int t = 0; t < T; ++t)
        for (int r = 0; r < rows; ++r) {
          const bool streamed = T <= 4;
          double want = 0, scale = 0;
          for (int k = 0; k < cols; ++k) {
            const double xk = streamed ? x(t, k) : rounded[static_cast<std::size_t>(t) * cols + k];
            want += xk * s.widened[static_cast<std::size_t>(r) * cols + k];
            scale += std::abs(xk * s.widened[static_cast<std::size_t>(r) * cols + k]);
          }
          ASSERT_NEAR(y(t, r), want, 1e-6 * scale + 1e-6) << rows << "x" << cols << " T " << T << " at (" << t << ", " << r << ")";
          worst_rounding_effect = std::max(worst_rounding_effect, std::abs(double(y(t, r)) - reference(t, r)));
        }
      if (T > 4) {
        EXPECT_GT(worst_rounding_effect, 0.0) << "the BF16 path was not taken";
      }
    }
  }
  const Stored h(DType::F16, 40, 30, 3);
  WeightMatrix f16(DType::F16, h.bytes.data(), 40, 30);
  RowMatrix x = RowMatrix::Random(9, 30), plain, set;
  f16.multiply_transposed(x, plain);
  f16.set_precision(MatmulPrecision::BF16);
  f16.multiply_transposed(x, set);
  EXPECT_TRUE(plain.cwiseEqual(set).all());
  EXPECT_EQ(parse_matmul_precision("bf16", "--matmul"), MatmulPrecision::BF16);
  EXPECT_THROW_WITH(parse_matmul_precision("int8", "--matmul"), Error, "--matmul: matmul precision 'int8'");
}

// Int8 rows with a scale each: every path (the decode kernel, the blocked F32 GEMM, the BF16
// matmul over dequantised blocks) computes with W[r] = q[r] * scale[r].
TEST(WeightMatrix, Int8RowsWithScalesMatchTheDequantisedProductOnOddShapes) {
  std::mt19937 rng(11);
  std::normal_distribution<float> n(0.0f, 1.0f);
  for (auto [rows, cols] : {std::pair{37, 29}, std::pair{3, 1}, std::pair{65, 100}, std::pair{600, 33}}) {
    std::vector<float> w(static_cast<std::size_t>(rows) * cols);
    for (float& v : w) v = n(rng) * 0.1f;
    const Int8Rows q = quantize_int8_rows(w, rows, cols);
    const std::vector<std::byte> bytes = convert_from_f32(DType::I8, q.values);
    for (MatmulPrecision precision : {MatmulPrecision::F32, MatmulPrecision::BF16}) {
      WeightMatrix m(DType::I8, bytes.data(), rows, cols, q.scales.data());
      m.set_precision(precision);
      for (int T : {1, 2, 3, 4, 5, 17}) {
        RowMatrix x(T, cols), y;
        for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = n(rng);
        m.multiply_transposed(x, y);
        const bool rounded = precision == MatmulPrecision::BF16 && T > 4;
        for (int t = 0; t < T; ++t)
          for (int r = 0; r < rows; ++r) {
            double want = 0, scale = 0;
            for (int k = 0; k < cols; ++k) {
              const std::size_t i = static_cast<std::size_t>(r) * cols + k;
              const double wk = rounded ? double(Eigen::bfloat16(q.values[i] * q.scales[r])) : double(q.values[i] * q.scales[r]);
              const double xk = rounded ? double(Eigen::bfloat16(x(t, k))) : double(x(t, k));
              want += xk * wk;
              scale += std::abs(xk * wk);
            }
            ASSERT_NEAR(y(t, r), want, 1e-6 * scale + 1e-6) << to_string(precision) << " " << rows << "x" << cols << " T " << T;
          }
      }
    }
    // The quantisation: |q| <= 127, one row's largest magnitude at 127, within half a step of w.
    for (int r = 0; r < rows; ++r) {
      float largest = 0;
      for (int k = 0; k < cols; ++k) {
        const std::size_t i = static_cast<std::size_t>(r) * cols + k;
        largest = std::max(largest, std::abs(q.values[i]));
        EXPECT_LE(std::abs(q.values[i] * q.scales[r] - w[i]), 0.5f * q.scales[r] * 1.0001f);
      }
      EXPECT_EQ(largest, 127.0f) << "row " << r;
    }
  }
  EXPECT_THROW_WITH(WeightMatrix(DType::I8, nullptr, 2, 2), Error, "int8 elements need row scales");
}

TEST(WeightMatrix, AnXOfTheWrongWidthIsAnErrorNamingBothWidths) {
  const Stored s(DType::BF16, 8, 20, 1);
  const WeightMatrix w(DType::BF16, s.bytes.data(), 8, 20);
  RowMatrix x(1, 21), y;
  EXPECT_THROW_WITH(w.multiply_transposed(x, y), Error, "21 columns, the weights 20");
}

// ctest runs this case a second time with ONEDNN_MAX_CPU_ISA=AVX512_CORE (WeightMatrix.Bf16FallbackOnACpuCappedBelowAvx512Bf16):
// BF16 is then unavailable, so asking for it warns once and computes exactly the F32 products.
TEST(WeightMatrix, WithoutBf16InstructionsBf16PrecisionFallsBackToF32) {
  const char* cap = std::getenv("ONEDNN_MAX_CPU_ISA");
  if (!cap || std::string(cap) != "AVX512_CORE") GTEST_SKIP() << "runs under ONEDNN_MAX_CPU_ISA=AVX512_CORE (ctest's WeightMatrix.Bf16FallbackOnACpuCappedBelowAvx512Bf16)";
  EXPECT_FALSE(cpu_runs_bf16());
  testing::internal::CaptureStderr();
  EXPECT_EQ(runnable_precision(MatmulPrecision::BF16), MatmulPrecision::F32);
  EXPECT_EQ(runnable_precision(MatmulPrecision::F32), MatmulPrecision::F32);
  const Stored s(DType::BF16, 40, 70, 3);
  WeightMatrix asked(DType::BF16, s.bytes.data(), 40, 70);
  asked.set_precision(MatmulPrecision::BF16);
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("no AVX-512 BF16; computing in f32"), std::string::npos) << err;
  EXPECT_EQ(err.find("warning", err.find("warning") + 1), std::string::npos) << "warned twice: " << err;
  EXPECT_EQ(asked.precision(), MatmulPrecision::F32);
  const WeightMatrix plain(DType::BF16, s.bytes.data(), 40, 70);
  for (int T : {1, 9}) {
    const RowMatrix x = RowMatrix::Random(T, 70);
    RowMatrix a, b;
    asked.multiply_transposed(x, a);
    plain.multiply_transposed(x, b);
    EXPECT_TRUE(a.cwiseEqual(b).all()) << "T " << T;
  }
}

}  // namespace
}  // namespace uniwm::worldmodel
