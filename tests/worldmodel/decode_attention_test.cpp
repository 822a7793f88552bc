#include "worldmodel/decode_attention.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "worldmodel/layers.h"
#include "worldmodel/transformer.h"

namespace uniwm::worldmodel {
namespace {

// Odd shapes: a head width that is no multiple of the vector width, grouped-query heads, and
// positions that end mid-chunk.
constexpr int kHeads = 6, kKvHeads = 2, kHeadDim = 12, kKeys = 203, kMemoryRows = 37;

RowMatrix random_matrix(std::mt19937& rng, int rows, int cols, float scale = 1.0f) {
  std::normal_distribution<float> normal(0.0f, scale);
  RowMatrix x(rows, cols);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = normal(rng);
  return x;
}

// softmax(q [K_mem; K]^T / sqrt(d)) [V_mem; V] per head, in double precision.
RowMatrix direct_attention(const RowMatrix& q, const RowMatrix& k, const RowMatrix& v, int keys, const RowMatrix* mk,
                           const RowMatrix* mv) {
  RowMatrix out(1, kHeads * kHeadDim);
  for (int h = 0; h < kHeads; ++h) {
    const int g = h / (kHeads / kKvHeads);
    std::vector<double> s;
    std::vector<const float*> values;
    auto add = [&](const RowMatrix& K, const RowMatrix& V, int row) {
      double dot = 0;
      for (int e = 0; e < kHeadDim; ++e) dot += double(q(0, h * kHeadDim + e)) * K(row, g * kHeadDim + e);
      s.push_back(dot / std::sqrt(double(kHeadDim)));
      values.push_back(&V(row, g * kHeadDim));
    };
    if (mk)
      for (int j = 0; j < mk->rows(); ++j) add(*mk, *mv, j);
    for (int j = 0; j < keys; ++j) add(k, v, j);
    const double mx = *std::max_element(s.begin(), s.end());
    double z = 0;
    for (double& x : s) z += (x = std::exp(x - mx));
    for (int e = 0; e < kHeadDim; ++e) {
      double o = 0;
      for (std::size_t j = 0; j < s.size(); ++j) o += s[j] / z * values[j][e];
      out(0, h * kHeadDim + e) = static_cast<float>(o);
    }
  }
  return out;
}

struct DecodeInputs {
  std::mt19937 rng{3};
  // The cache holds more rows than the token sees: the rows past `keys` must be ignored.
  RowMatrix k = random_matrix(rng, kKeys + 9, kKvHeads * kHeadDim, 0.5f), v = random_matrix(rng, kKeys + 9, kKvHeads * kHeadDim);
  RowMatrix mk = random_matrix(rng, kMemoryRows, kKvHeads * kHeadDim, 0.5f), mv = random_matrix(rng, kMemoryRows, kKvHeads * kHeadDim);
  RowMatrix q = random_matrix(rng, 1, kHeads * kHeadDim);
  RowMatrix run(bool with_memory) {
    RowMatrix out(1, kHeads * kHeadDim);
    decode_attention(q.data(), k, v, kKeys, with_memory ? &mk : nullptr, with_memory ? &mv : nullptr, kHeads, kKvHeads, out.data());
    return out;
  }
};

TEST(DecodeAttention, MatchesADirectComputationOnOddShapes) {
  DecodeInputs in;
  for (int i = kKeys; i < in.k.rows(); ++i) in.k.row(i).setConstant(1e4f), in.v.row(i).setConstant(1e4f);  // unseen rows
  for (bool with_memory : {false, true}) {
    const RowMatrix out = in.run(with_memory);
    const RowMatrix want = direct_attention(in.q, in.k, in.v, kKeys, with_memory ? &in.mk : nullptr, with_memory ? &in.mv : nullptr);
    for (int c = 0; c < out.cols(); ++c) EXPECT_NEAR(out(0, c), want(0, c), 1e-5) << "column " << c << " memory " << with_memory;
  }
}

TEST(DecodeAttention, TheSameBitsForAnyThreadCount) {
  DecodeInputs in;
  set_num_threads(1);
  const RowMatrix one = in.run(true);
  set_num_threads(2);
  const RowMatrix two = in.run(true);
  set_num_threads(1);
  EXPECT_TRUE((one.array() == two.array()).all());
}

// causal_attention hands a single query to the decode kernel, with the memory only where the
// token's position lies in the memory's query span; it agrees with the blocked prompt path,
// which computes the same token as the last row of a longer run.
TEST(DecodeAttention, CausalAttentionOfOneTokenAgreesWithTheLastRowOfAPrompt) {
  DecodeInputs in;
  const int first = kKeys - 1;
  const RowMatrix queries = random_matrix(in.rng, 5, kHeads * kHeadDim);
  for (bool in_span : {false, true}) {
    const MemoryKv memory{&in.mk, &in.mv, in_span ? 0 : first + 1, 1 << 30};
    RowMatrix prompt, single;
    causal_attention(queries, in.k, in.v, first - 4, memory, kHeads, kKvHeads, prompt, nullptr);
    causal_attention(queries.bottomRows(1), in.k, in.v, first, memory, kHeads, kKvHeads, single, nullptr);
    const RowMatrix want = direct_attention(queries.bottomRows(1), in.k, in.v, kKeys, in_span ? &in.mk : nullptr, in_span ? &in.mv : nullptr);
    for (int c = 0; c < single.cols(); ++c) {
      EXPECT_NEAR(single(0, c), prompt(4, c), 1e-5) << "column " << c << " in span " << in_span;
      EXPECT_NEAR(single(0, c), want(0, c), 1e-5) << "column " << c << " in span " << in_span;
    }
  }
}

}  // namespace
}  // namespace uniwm::worldmodel
