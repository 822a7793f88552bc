#include "memory/hierarchical_memory.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>

#include "../test_util.h"
#include "worldmodel/error.h"

namespace uniwm::memory {
namespace {

RowMatrix m2(float a, float b, float c, float d) {
  RowMatrix m(2, 2);
  m << a, b, c, d;
  return m;
}

IntraStepMemory entry(int step, RowMatrix k, RowMatrix v, int layer = 4) {
  IntraStepMemory e;
  e.step = step;
  e.layers.push_back({layer, std::move(k), std::move(v)});
  return e;
}

TEST(Memory, SpreadLayersMatchesThePaper) {
  EXPECT_EQ(spread_layers(32, 5), (std::vector<int>{0, 7, 15, 23, 31}));
  EXPECT_EQ(spread_layers(6, 5), (std::vector<int>{0, 1, 2, 3, 5}));
  EXPECT_EQ(spread_layers(3, 5), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(spread_layers(8, 1), (std::vector<int>{7}));
}

TEST(Memory, FusionMatchesHandComputedValues) {
  CrossStepBank bank;
  bank.append(entry(0, m2(1, 0, 0, 1), m2(10, 10, 10, 10)));   // cos 1
  bank.append(entry(1, m2(0, 1, 1, 0), m2(20, 20, 20, 20)));   // cos 0
  bank.append(entry(2, m2(1, 0, 0, 0.5), m2(30, 30, 30, 30))); // cos 1.5 / (sqrt 2 sqrt 1.25)
  const IntraStepMemory cur = entry(3, m2(1, 0, 0, 1), m2(1, 2, 3, 4));
  MemoryConfig c;
  c.top_k = 2;
  c.gamma = 0.2;
  FusionTrace trace;
  const auto fused = fuse(cur, bank, c, &trace);
  ASSERT_EQ(fused.layers.size(), 1u);
  const auto& f = fused.layers[0];
  EXPECT_EQ(f.layer, 4);
  ASSERT_EQ(f.k.rows(), 6);
  // Selected: step 0 (cos 1) and step 2 (cos 0.9487); alpha = softmax(-0.2 * (3 - t_m)).
  const double e0 = std::exp(-0.2 * 3), e2 = std::exp(-0.2 * 1);
  const double a0 = e0 / (e0 + e2), a2 = e2 / (e0 + e2);
  ASSERT_EQ(trace.per_layer[0].size(), 2u);
  EXPECT_EQ(trace.per_layer[0][0].step, 0);
  EXPECT_NEAR(trace.per_layer[0][0].similarity, 1.0, 1e-12);
  EXPECT_NEAR(trace.per_layer[0][0].weight, a0, 1e-12);
  EXPECT_EQ(trace.per_layer[0][1].step, 2);
  EXPECT_NEAR(trace.per_layer[0][1].similarity, 1.5 / (std::sqrt(2.0) * std::sqrt(1.25)), 1e-6);
  EXPECT_NEAR(trace.per_layer[0][1].weight, a2, 1e-12);
  EXPECT_NEAR(a0, 0.40131, 1e-5);
  // Rows: current, then alpha-weighted selected entries in selection order.
  EXPECT_EQ(f.k.topRows(2), m2(1, 0, 0, 1));
  EXPECT_EQ(f.v.topRows(2), m2(1, 2, 3, 4));
  EXPECT_NEAR(f.k(2, 0), a0, 1e-6);
  EXPECT_NEAR(f.v(3, 1), 10 * a0, 1e-5);
  EXPECT_NEAR(f.k(5, 1), 0.5 * a2, 1e-6);
  EXPECT_NEAR(f.v(4, 0), 30 * a2, 1e-5);
}

TEST(Memory, PublishedCodeSettingsForAModelOfAnyDepth) {
  const MemoryConfig pc = MemoryConfig::published_code();
  EXPECT_TRUE(pc.replace_queries);
  EXPECT_TRUE(pc.current_span_only);
  EXPECT_EQ(MemoryConfig::published_code_for(32).layers, (std::vector<int>{7, 13, 19, 25, 31}));
  EXPECT_EQ(MemoryConfig::published_code_for(20).layers, (std::vector<int>{7, 13, 19}));
  // Below layer 7: layer 0, whose replaced queries reach later tokens through the layers above.
  EXPECT_EQ(MemoryConfig::published_code_for(2).layers, (std::vector<int>{0}));
  MemoryConfig c = MemoryConfig::published_code_for(32);
  c.layers = pc.layers;
  EXPECT_EQ(c, pc);
  // The setting travels in JSON and is named where two stores differ.
  EXPECT_TRUE(MemoryConfig::from_json(pc.to_json(), "x").replace_queries);
  MemoryConfig paper = pc;
  paper.replace_queries = false;
  EXPECT_NE(first_difference(pc, paper).find("replace_queries"), std::string::npos);
}

TEST(Memory, PublishedScalingAndEmptyBank) {
  CrossStepBank bank;
  const IntraStepMemory cur = entry(1, m2(1, 2, 3, 4), m2(5, 6, 7, 8));
  MemoryConfig pc = MemoryConfig::published_code();
  // No history: the current entry alone, unscaled.
  auto f = fuse(cur, bank, pc);
  EXPECT_EQ(f.layers[0].k, cur.layers[0].k);
  bank.append(entry(0, m2(1, 1, 1, 1), m2(2, 2, 2, 2)));
  f = fuse(cur, bank, pc);
  ASSERT_EQ(f.layers[0].k.rows(), 4);
  EXPECT_NEAR(f.layers[0].k(0, 1), 0.2, 1e-6);     // current x 0.1
  EXPECT_NEAR(f.layers[0].v(2, 0), 2 * 0.1, 1e-6);  // alpha 1 x 0.1
  EXPECT_TRUE(pc.current_span_only);
  EXPECT_EQ(pc.layers, (std::vector<int>{7, 13, 19, 25, 31}));
}

TEST(Memory, TopKAndOnlyThePast) {
  CrossStepBank bank;
  for (int s = 0; s < 6; ++s) bank.append(entry(s, m2(1, float(s), 0, 1), m2(0, 0, 0, 0)));
  MemoryConfig c;
  c.top_k = 3;
  FusionTrace trace;
  const auto f = fuse(entry(4, m2(1, 4, 0, 1), m2(0, 0, 0, 0)), bank, c, &trace);
  ASSERT_EQ(trace.per_layer[0].size(), 3u);
  for (const auto& p : trace.per_layer[0]) EXPECT_LT(p.step, 4);  // step 4 and 5 are not in the past
  EXPECT_EQ(trace.per_layer[0][0].step, 3);  // the most similar key
  c.top_k = 0;
  EXPECT_EQ(fuse(entry(4, m2(1, 4, 0, 1), m2(0, 0, 0, 0)), bank, c).layers[0].k.rows(), 2);
  bank.reset();
  EXPECT_EQ(bank.size(), 0u);
}

TEST(Memory, APlanAppliedToACopyOfTheBankGivesTheSameBits) {
  CrossStepBank bank, copy;
  for (int s = 0; s < 5; ++s) {
    auto e = entry(s, m2(1, float(s) * 0.37f, 0.5f, 1), m2(float(s), 1.3f, -0.7f, 2));
    bank.append(e);
    copy.append(std::move(e));
  }
  MemoryConfig c = MemoryConfig::published_code();
  const auto current = entry(5, m2(1, 1.1f, 0.5f, 1), m2(3, 2, 1, 0));
  const FusionPlan plan = plan_fusion(current, bank, c);
  ASSERT_EQ(plan.per_layer.size(), 1u);
  EXPECT_EQ(plan.per_layer[0].size(), 3u);
  EXPECT_FLOAT_EQ(plan.current_factor, 0.1f);
  ASSERT_TRUE(has_entries_for(copy, plan));
  const auto here = fuse(current, bank, c);
  const auto there = apply_fusion(current, copy, plan);
  ASSERT_EQ(there.layers.size(), 1u);
  EXPECT_EQ(std::memcmp(here.layers[0].k.data(), there.layers[0].k.data(), sizeof(float) * here.layers[0].k.size()), 0);
  EXPECT_EQ(std::memcmp(here.layers[0].v.data(), there.layers[0].v.data(), sizeof(float) * here.layers[0].v.size()), 0);
  // A holder that lacks a picked entry finds out before applying, and applying names the step.
  CrossStepBank partial;
  partial.append(entry(0, m2(1, 0, 0.5f, 1), m2(0, 1.3f, -0.7f, 2)));
  EXPECT_FALSE(has_entries_for(partial, plan));
  EXPECT_THROW_WITH(apply_fusion(current, partial, plan), Error, "is not in the bank");
  EXPECT_EQ(bank.find_step(3)->step, 3);
  EXPECT_EQ(bank.find_step(9), nullptr);
}

TEST(Memory, BadInputIsAnError) {
  CrossStepBank bank;
  bank.append(entry(2, m2(1, 0, 0, 1), m2(0, 0, 0, 0)));
  EXPECT_THROW_WITH(bank.append(entry(1, m2(1, 0, 0, 1), m2(0, 0, 0, 0))), Error, "steps must increase");
  RowMatrix wide(2, 3);
  wide.setOnes();
  EXPECT_THROW_WITH(fuse(entry(3, wide, wide), bank, MemoryConfig{}), Error, "shapes [2, 3] and [2, 2]");
  EXPECT_THROW_WITH(fuse(entry(3, m2(1, 0, 0, 1), m2(0, 0, 0, 0), 9), bank, MemoryConfig{}), Error, "no entry for layer 9");
  nlohmann::json j = MemoryConfig{}.to_json();
  j["gama"] = 0.3;
  EXPECT_THROW_WITH(MemoryConfig::from_json(j, "cfg.json"), Error, "unknown field 'memory.gama'");
  j = MemoryConfig{}.to_json();
  j["top_k"] = -1;
  EXPECT_THROW_WITH(MemoryConfig::from_json(j, "cfg.json"), Error, "top_k");
  const auto back = MemoryConfig::from_json(MemoryConfig::published_code().to_json(), "x");
  EXPECT_EQ(back.to_json(), MemoryConfig::published_code().to_json());
}

}  // namespace
}  // namespace uniwm::memory
