#include "worldmodel/optimizer.h"

#include <gtest/gtest.h>

#include <cmath>

#include "../test_util.h"
#include "worldmodel/backprop.h"
#include "worldmodel/cpu_features.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

ParameterSet two_tensors() {
  ParameterSet p;
  p.declare("w", {2, 2});
  p.declare("b", {2});
  p.allocate();
  return p;
}

TEST(AdamW, FirstStepMatchesTheClosedForm) {
  ParameterSet p = two_tensors(), g = p.zeros_like();
  for (std::size_t i = 0; i < p.size(); ++i) {
    p.values()[i] = 1.0f;
    g.values()[i] = 0.1f * static_cast<float>(i + 1);
  }
  AdamWConfig c;
  c.lr = 0.01f;
  c.weight_decay = 0.1f;
  c.clip_norm = 0.0f;
  AdamW opt(p, c);
  const double norm = opt.step(p, g);
  EXPECT_NEAR(norm, std::sqrt(0.01 + 0.04 + 0.09 + 0.16 + 0.25 + 0.36), 1e-6);
  // Step 1 with bias correction: update = g / (|g| + eps) = sign(g) = 1; decay on matrices only.
  EXPECT_NEAR(p.tensor("w")[0], 1.0f - 0.01f * (1.0f + 0.1f), 1e-6);
  EXPECT_NEAR(p.tensor("b")[0], 1.0f - 0.01f, 1e-6);
}

TEST(AdamW, ClippingAndScheduleAndNonFiniteGradients) {
  ParameterSet p = two_tensors(), g = p.zeros_like();
  g.tensor("w")[0] = 30.0f;
  g.tensor("w")[1] = 40.0f;
  AdamWConfig c;
  c.clip_norm = 1.0f;
  c.warmup_steps = 10;
  c.total_steps = 110;
  c.lr = 1.0f;
  c.min_lr_ratio = 0.1f;
  AdamW opt(p, c);
  EXPECT_FLOAT_EQ(opt.lr_at(0), 0.1f);
  EXPECT_FLOAT_EQ(opt.lr_at(9), 1.0f);
  EXPECT_NEAR(opt.lr_at(60), 0.55f, 1e-6);  // half way through the cosine
  EXPECT_NEAR(opt.lr_at(110), 0.1f, 1e-6);
  EXPECT_NEAR(opt.lr_at(500), 0.1f, 1e-6);
  EXPECT_NEAR(opt.step(p, g), 50.0, 1e-9);
  g.tensor("b")[1] = std::nanf("");
  const std::vector<float> before(p.values().begin(), p.values().end());
  EXPECT_THROW_WITH(opt.step(p, g), Error, "gradient of 'b' is not finite");
  EXPECT_TRUE(std::equal(before.begin(), before.end(), p.values().begin()));
}

TEST(AdamW, SaveLoadResumesIdentically) {
  test::TempDir dir;
  ParameterSet p = two_tensors(), g = p.zeros_like();
  for (std::size_t i = 0; i < g.size(); ++i) g.values()[i] = 0.3f - 0.1f * i;
  AdamW a(p, AdamWConfig{});
  a.step(p, g);
  a.save(dir / "opt.safetensors");
  ParameterSet q = p;
  AdamW b(q, AdamWConfig{});
  b.load(dir / "opt.safetensors");
  EXPECT_EQ(b.steps_taken(), 1);
  a.step(p, g);
  b.step(q, g);
  EXPECT_TRUE(std::equal(p.values().begin(), p.values().end(), q.values().begin()));
}

TEST(AdamW, AccumulatedGradientsEqualTheFullBatchAndTrainingLowersTheLoss) {
  ModelConfig c;
  c.vocab_size = 31;
  c.hidden_size = 16;
  c.intermediate_size = 24;
  c.num_hidden_layers = 2;
  c.num_attention_heads = 2;
  c.num_key_value_heads = 2;
  c.max_position_embeddings = 32;
  Model m = Model::random(c, 3, 0.1f);
  const std::vector<int> seq = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
  LossSpec spec;
  CrossEntropyTerm ce;
  for (int t = 0; t + 1 < static_cast<int>(seq.size()); ++t) ce.targets.push_back({t, seq[t + 1], 1.0f});
  spec.cross_entropy.push_back(ce);
  // Two half-weighted passes accumulate to one full pass.
  ParameterSet g1 = m.weights().zeros_like(), g2 = m.weights().zeros_like();
  forward_backward(m, nullptr, seq, spec, {&g1, nullptr});
  forward_backward(m, nullptr, seq, spec, {&g2, nullptr});
  forward_backward(m, nullptr, seq, spec, {&g2, nullptr});
  scale_in_place(g2, 0.5f);
  for (std::size_t i = 0; i < g1.size(); ++i) ASSERT_NEAR(g1.values()[i], g2.values()[i], 1e-6);
  AdamWConfig oc;
  oc.lr = 1e-2f;
  AdamW opt(m.weights(), oc);
  const double start = forward_backward(m, nullptr, seq, spec).total;
  for (int s = 0; s < 60; ++s) {
    zero(g1);
    forward_backward(m, nullptr, seq, spec, {&g1, nullptr});
    opt.step(m.weights(), g1);
  }
  const double end = forward_backward(m, nullptr, seq, spec).total;
  EXPECT_LT(end, 0.2 * start) << start << " -> " << end;
}

// Mixed precision (BF16 products, F32 master weights and optimizer state) follows the F32 loss
// curve of the same seed within a few percent, lowers the loss as far, and really runs in BF16
// (the curves are not identical).
TEST(AdamW, MixedPrecisionTrainingFollowsTheF32LossCurve) {
  if (!cpu_runs_bf16()) GTEST_SKIP() << "no AVX-512 BF16 here: bf16 falls back to f32";
  ModelConfig c;
  c.vocab_size = 61;
  c.hidden_size = 32;
  c.intermediate_size = 52;
  c.num_hidden_layers = 2;
  c.num_attention_heads = 4;
  c.num_key_value_heads = 4;
  c.max_position_embeddings = 64;
  std::vector<int> seq;
  for (int t = 0; t < 48; ++t) seq.push_back((t * 17 + 5) % 61);
  LossSpec spec;
  CrossEntropyTerm ce;
  for (int t = 0; t + 1 < static_cast<int>(seq.size()); ++t) ce.targets.push_back({t, seq[t + 1], 1.0f});
  spec.cross_entropy.push_back(ce);
  auto curve = [&](MatmulPrecision precision) {
    Model m = Model::random(c, 7, 0.1f);
    m.set_matmul_precision(precision);
    AdamWConfig oc;
    oc.lr = 1e-2f;
    AdamW opt(m.weights(), oc);
    ParameterSet g = m.weights().zeros_like();
    std::vector<double> losses;
    for (int s = 0; s < 50; ++s) {
      zero(g);
      losses.push_back(forward_backward(m, nullptr, seq, spec, {&g, nullptr}).total);
      opt.step(m.weights(), g);
    }
    return losses;
  };
  const auto f32 = curve(MatmulPrecision::F32), bf16 = curve(MatmulPrecision::BF16);
  ASSERT_NEAR(bf16.front(), f32.front(), 0.01 * f32.front()) << "the same model before any step";
  EXPECT_LT(bf16.back(), 0.2 * bf16.front()) << bf16.front() << " -> " << bf16.back();
  double worst = 0;
  bool differs = false;
  for (std::size_t s = 0; s < f32.size(); ++s) {
    worst = std::max(worst, std::abs(bf16[s] - f32[s]));
    differs = differs || bf16[s] != f32[s];
  }
  EXPECT_LT(worst, 0.05 * f32.front()) << "the BF16 curve leaves the F32 one";
  EXPECT_TRUE(differs) << "the BF16 products were not taken";
}

}  // namespace
}  // namespace uniwm::worldmodel
