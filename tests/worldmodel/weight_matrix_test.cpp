// WeightMatrix's products over stored BF16/F16 elements (the decode kernel for a few rows of x,
// the blocked GEMM for more) against a double-precision product of the same widened values,
// on shapes that are not multiples of the vector width.
#include "worldmodel/weight_matrix.h"

#include <gtest/gtest.h>

#include <random>

#include "../test_util.h"
#include "worldmodel/error.h"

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

TEST(WeightMatrix, AnXOfTheWrongWidthIsAnErrorNamingBothWidths) {
  const Stored s(DType::BF16, 8, 20, 1);
  const WeightMatrix w(DType::BF16, s.bytes.data(), 8, 20);
  RowMatrix x(1, 21), y;
  EXPECT_THROW_WITH(w.multiply_transposed(x, y), Error, "21 columns, the weights 20");
}

}  // namespace
}  // namespace uniwm::worldmodel
