// Finite-difference check of the explicit backward: every model tensor, the LoRA parameters,
// and each of the three loss heads, for pre-norm and swin-norm blocks with grouped-query heads.
#include "worldmodel/backprop.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "../test_util.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

ModelConfig tiny(bool swin) {
  ModelConfig c;
  c.vocab_size = 23;
  c.hidden_size = 16;
  c.intermediate_size = 20;
  c.num_hidden_layers = 2;
  c.num_attention_heads = 4;
  c.num_key_value_heads = 2;
  c.max_position_embeddings = 32;
  c.swin_norm = swin;
  return c;
}

const std::vector<int> kTokens = {1, 7, 3, 12, 22, 0, 5, 9, 14, 2};

struct Specs {
  RowMatrix distance;
  LossSpec ce, restricted, codebook, all;
  Specs() {
    std::mt19937 rng(3);
    std::normal_distribution<float> n(0.0f, 1.0f);
    RowMatrix book(8, 4);
    for (Eigen::Index i = 0; i < book.size(); ++i) book.data()[i] = n(rng);
    distance = codebook_distances(book, false);
    ce.cross_entropy.push_back({{{0, 7, 1.0f}, {1, 3, 0.5f}, {2, 12, 2.0f}, {3, 22, 1.0f}}, 1.0f, 0.1f});
    restricted.restricted.push_back({Segment{5, 3}, {{4, 5, 1.0f}, {5, 7, 1.0f}}, 0.7f, 0.0f});
    codebook.codebook.push_back({Segment{10, 8}, &distance, {{6, 14, 1.0f}, {7, 11, 1.0f}, {8, 17, 0.5f}}, 1.3f});
    all.cross_entropy = ce.cross_entropy;
    all.restricted = restricted.restricted;
    all.codebook = codebook.codebook;
  }
};

double loss_of(const Model& m, const LoraAdapters* lora, const LossSpec& spec) {
  return forward_backward(m, lora, kTokens, spec).total;
}

// Central difference on `values[i]`, restoring it afterwards.
template <typename F>
double numeric(float& value, F loss) {
  const float eps = 2e-3f, saved = value;
  value = saved + eps;
  const double up = loss();
  value = saved - eps;
  const double down = loss();
  value = saved;
  return (up - down) / (2.0 * eps);
}

void expect_close(double analytic, double num, const std::string& what) {
  EXPECT_NEAR(analytic, num, 2e-3 + 3e-2 * std::max(std::fabs(analytic), std::fabs(num))) << what;
}

TEST(Backprop, EveryModelTensorMatchesFiniteDifferences) {
  const Specs specs;
  for (bool swin : {false, true}) {
    Model m = Model::random(tiny(swin), 11, 0.3f, 0.3f);
    for (const LossSpec* spec : {&specs.ce, &specs.restricted, &specs.codebook, &specs.all}) {
      ParameterSet grads = m.weights().zeros_like();
      forward_backward(m, nullptr, kTokens, *spec, {&grads, nullptr});
      std::mt19937 rng(5);
      int checked = 0, nonzero = 0;
      for (const auto& info : m.weights().tensors()) {
        auto values = m.weights().tensor(info.name);
        auto g = grads.tensor(info.name);
        for (int k = 0; k < 3; ++k) {
          const std::size_t i = rng() % info.size;
          const double num = numeric(values[i], [&] { return loss_of(m, nullptr, *spec); });
          expect_close(g[i], num, (swin ? "swin " : "pre-norm ") + info.name + "[" + std::to_string(i) + "]");
          ++checked;
          nonzero += std::fabs(g[i]) > 1e-4;
        }
      }
      EXPECT_EQ(checked, 3 * static_cast<int>(m.weights().tensors().size()));
      EXPECT_GT(nonzero, checked / 3);  // the check is not vacuous
    }
  }
}

TEST(Backprop, LoraParametersMatchFiniteDifferencesAndTheBaseStaysFrozen) {
  const Specs specs;
  for (bool on_o : {false, true}) {
    Model m = Model::random(tiny(false), 12, 0.3f, 0.3f);
    LoraConfig lc;
    lc.rank = 3;
    lc.alpha = 6.0f;
    lc.adapt_o_proj = on_o;
    lc.seed = 4;
    LoraAdapters lora(m.config(), lc);
    // B starts at zero; make it non-zero so that A's gradient is too.
    std::mt19937 rng(9);
    std::normal_distribution<float> n(0.0f, 0.3f);
    for (const auto& info : lora.params().tensors())
      if (info.name.find("lora_B") != std::string::npos)
        for (auto& v : lora.params().tensor(info.name)) v = n(rng);
    ParameterSet grads = lora.params().zeros_like();
    const std::vector<float> base_before(m.weights().values().begin(), m.weights().values().end());
    forward_backward(m, &lora, kTokens, specs.all, {nullptr, &grads});
    EXPECT_EQ(lora.params().tensors().size(), static_cast<std::size_t>(2 * 2 * (on_o ? 4 : 3)));
    for (const auto& info : lora.params().tensors()) {
      auto values = lora.params().tensor(info.name);
      auto g = grads.tensor(info.name);
      for (int k = 0; k < 4; ++k) {
        const std::size_t i = rng() % info.size;
        const double num = numeric(values[i], [&] { return loss_of(m, &lora, specs.all); });
        expect_close(g[i], num, info.name + "[" + std::to_string(i) + "]");
      }
    }
    EXPECT_TRUE(std::equal(base_before.begin(), base_before.end(), m.weights().values().begin()));
  }
}

TEST(Backprop, LoraWithZeroBIsTheBaseModelAndMergesExactly) {
  const Specs specs;
  Model m = Model::random(tiny(false), 13, 0.3f, 0.3f);
  LoraAdapters lora(m.config(), LoraConfig{4, 8.0f, true, 1});
  EXPECT_DOUBLE_EQ(loss_of(m, &lora, specs.all), loss_of(m, nullptr, specs.all));
  std::mt19937 rng(2);
  std::normal_distribution<float> n(0.0f, 0.2f);
  for (const auto& info : lora.params().tensors())
    if (info.name.find("lora_B") != std::string::npos)
      for (auto& v : lora.params().tensor(info.name)) v = n(rng);
  const double adapted = loss_of(m, &lora, specs.all);
  EXPECT_NE(adapted, loss_of(m, nullptr, specs.all));
  test::TempDir dir;
  lora.save(dir / "adapter_model.safetensors");
  const LoraAdapters back = LoraAdapters::load(dir / "adapter_model.safetensors", m.config());
  EXPECT_EQ(back.config().rank, 4);
  EXPECT_TRUE(back.config().adapt_o_proj);
  EXPECT_DOUBLE_EQ(loss_of(m, &back, specs.all), adapted);
  lora.merge_into(m);
  EXPECT_NEAR(loss_of(m, nullptr, specs.all), adapted, 1e-5);
}

TEST(Losses, ValuesMatchHandComputation) {
  RowMatrix logits(2, 4);
  logits << 1.0f, 2.0f, 3.0f, 4.0f, 0.0f, 0.0f, 0.0f, 0.0f;
  LossSpec spec;
  spec.cross_entropy.push_back({{{0, 3, 1.0f}, {1, 0, 3.0f}}, 1.0f, 0.0f});
  auto v = compute_losses(logits, spec, nullptr);
  const double lse0 = std::log(std::exp(1.0) + std::exp(2.0) + std::exp(3.0) + std::exp(4.0));
  EXPECT_NEAR(v.cross_entropy[0], (1.0 * (lse0 - 4.0) + 3.0 * std::log(4.0)) / 4.0, 1e-6);
  // Restricted to ids {2, 3}: -log(e^3 / (e^3 + e^4)).
  spec = {};
  spec.restricted.push_back({Segment{2, 2}, {{0, 2, 1.0f}}, 1.0f, 0.0f});
  v = compute_losses(logits, spec, nullptr);
  EXPECT_NEAR(v.restricted[0], std::log(std::exp(3.0) + std::exp(4.0)) - 3.0, 1e-6);
  // Expected distance with uniform logits is the mean distance of the target's row.
  RowMatrix d(4, 4);
  d << 0, 1, 2, 3, 1, 0, 1, 2, 2, 1, 0, 1, 3, 2, 1, 0;
  spec = {};
  spec.codebook.push_back({Segment{0, 4}, &d, {{1, 1, 1.0f}}, 2.0f});
  v = compute_losses(logits, spec, nullptr);
  EXPECT_NEAR(v.codebook[0], 1.0, 1e-6);
  EXPECT_NEAR(v.total, 2.0, 1e-6);
  // Bad targets name the position.
  spec = {};
  spec.restricted.push_back({Segment{2, 2}, {{1, 0, 1.0f}}, 1.0f, 0.0f});
  EXPECT_THROW_WITH(compute_losses(logits, spec, nullptr), Error, "target id 0 at position 1");
  spec = {};
  spec.cross_entropy.push_back({{{2, 0, 1.0f}}, 1.0f, 0.0f});
  EXPECT_THROW_WITH(compute_losses(logits, spec, nullptr), Error, "position 2");
}

// Stop (id 0) against moving (ids 1..3): -log of the chosen group's share of both groups'
// mass; id 4 is outside both and gets no gradient. The gradient matches finite differences.
TEST(Losses, GroupDecisionIsTheGroupShareAndItsGradient) {
  RowMatrix logits(2, 5);
  logits << 2.0f, 0.5f, 1.0f, -1.0f, 7.0f, 0.3f, 0.0f, 0.0f, 0.0f, 0.0f;
  LossSpec spec;
  spec.decisions.push_back({Segment{0, 1}, Segment{1, 3}, {{0, true, 1.0f}, {1, false, 3.0f}}, 2.0f});
  RowMatrix grad = RowMatrix::Zero(2, 5);
  const auto v = compute_losses(logits, spec, &grad);
  const double m0 = std::exp(2.0), b0 = std::exp(0.5) + std::exp(1.0) + std::exp(-1.0);
  const double m1 = std::exp(0.3), b1 = 3.0;
  const double expected = (1.0 * -std::log(m0 / (m0 + b0)) + 3.0 * -std::log(b1 / (m1 + b1))) / 4.0;
  EXPECT_NEAR(v.decisions[0], expected, 1e-6);
  EXPECT_NEAR(v.total, 2.0 * expected, 1e-6);
  EXPECT_EQ(grad(0, 4), 0.0f);
  EXPECT_EQ(grad(1, 4), 0.0f);
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 4; ++c) {
      RowMatrix up = logits, down = logits;
      up(r, c) += 1e-3f;
      down(r, c) -= 1e-3f;
      const double numeric = (compute_losses(up, spec, nullptr).total - compute_losses(down, spec, nullptr).total) / 2e-3;
      EXPECT_NEAR(grad(r, c), numeric, 2e-3) << "row " << r << " id " << c;
    }
  spec.decisions[0].second = Segment{0, 2};
  EXPECT_THROW_WITH(compute_losses(logits, spec, nullptr), Error, "overlap");
  spec.decisions[0].second = Segment{1, 9};
  EXPECT_THROW_WITH(compute_losses(logits, spec, nullptr), Error, "outside the vocabulary");
  spec.decisions[0].second = Segment{1, 3};
  spec.decisions[0].targets.push_back({5, true, 1.0f});
  EXPECT_THROW_WITH(compute_losses(logits, spec, nullptr), Error, "position 5");
}

TEST(Losses, CodebookDistancesAreEuclidean) {
  RowMatrix book(3, 2);
  book << 0, 0, 3, 4, 0, 1;
  const RowMatrix d = codebook_distances(book, false);
  EXPECT_NEAR(d(0, 1), 5.0f, 1e-5);
  EXPECT_NEAR(d(1, 2), std::sqrt(9.0f + 9.0f), 1e-5);
  EXPECT_EQ(d(2, 2), 0.0f);
  EXPECT_NEAR(codebook_distances(book, true)(0, 1), 25.0f, 1e-4);
}

TEST(Backprop, BadSequencesAreErrors) {
  const Model m = Model::random(tiny(false), 1);
  EXPECT_THROW_WITH(forward_backward(m, nullptr, std::vector<int>{1, 23}, LossSpec{}), Error, "token id 23 at position 1");
  EXPECT_THROW_WITH(forward_backward(m, nullptr, std::vector<int>(33, 1), LossSpec{}), Error, "exceeds");
}

}  // namespace
}  // namespace uniwm::worldmodel
