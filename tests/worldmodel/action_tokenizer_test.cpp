#include "worldmodel/action_tokenizer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>

#include "../test_util.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

TEST(ActionBins, DefaultLayoutMatchesThePaper) {
  ActionBinTokenizer t;
  ASSERT_EQ(t.dims(), 3);
  EXPECT_EQ(t.bins_per_sign(0), 247);  // 0..246
  EXPECT_EQ(t.bins_per_sign(1), 247);
  EXPECT_EQ(t.bins_per_sign(2), 283);  // 0..282
  EXPECT_EQ(t.total_tokens(), 2 * (247 + 247 + 283));
}

TEST(ActionBins, FloorIsRobustToFloatingPointError) {
  ActionBinTokenizer t;
  // floor(0.29 / 0.01) is 28 in plain double arithmetic.
  ASSERT_EQ(static_cast<int>(std::floor(0.29 / 0.01)), 28);
  EXPECT_EQ(t.bin_of(0, 0.29).index, 29);
  EXPECT_EQ(t.bin_of(0, 0.57).index, 57);
  EXPECT_EQ(t.bin_of(0, 1.13).index, 113);
  EXPECT_EQ(t.bin_of(0, 0.299).index, 29);
  EXPECT_EQ(t.bin_of(0, 0.2999999).index, 29);
  EXPECT_EQ(t.bin_of(0, 0.0).index, 0);
  EXPECT_FALSE(t.bin_of(0, 0.0).negative);
  const auto neg = t.bin_of(2, -0.29);
  EXPECT_TRUE(neg.negative);
  EXPECT_EQ(neg.index, 29);
  // Every value exactly on the grid gets its own bin.
  for (int i = 0; i <= 246; ++i) EXPECT_EQ(t.bin_of(1, i * 0.01).index, i) << i;
}

TEST(ActionBins, TokenTextFollowsThePublishedSpelling) {
  ActionBinTokenizer t;
  EXPECT_EQ(t.token_text(t.bin_of(0, 0.29)), "<dx_pos_bin_29>");
  EXPECT_EQ(t.token_text(t.bin_of(1, -0.03)), "<dy_neg_bin_03>");
  EXPECT_EQ(t.token_text(t.bin_of(2, 1.5)), "<dyaw_pos_bin_150>");
  EXPECT_EQ(t.parse_token("<dyaw_pos_bin_150>"), t.bin_of(2, 1.5));
  EXPECT_EQ(t.parse_token("<dy_neg_bin_03>"), t.bin_of(1, -0.03));
  EXPECT_FALSE(t.parse_token("<dy_neg_bin_3>"));     // not canonical
  EXPECT_FALSE(t.parse_token("<dx_pos_bin_247>"));   // out of range
  EXPECT_FALSE(t.parse_token("<dz_pos_bin_01>"));    // unknown dim
  EXPECT_FALSE(t.parse_token("dx_pos_bin_01"));
  const auto bins = t.encode(std::vector<double>{0.29, -0.05, 0.1});
  EXPECT_EQ(t.action_text(bins), "Move by dx: <dx_pos_bin_29>, dy: <dy_neg_bin_05>, dyaw: <dyaw_pos_bin_10>");
}

TEST(ActionBins, OutOfRangeClampsAndIsReported) {
  ActionBinTokenizer t;
  std::vector<ClampedValue> clamped;
  const auto bins = t.encode(std::vector<double>{3.0, 0.5, -9.0}, &clamped);
  EXPECT_EQ(bins[0].index, 246);
  EXPECT_EQ(bins[1].index, 50);
  EXPECT_EQ(bins[2].index, 282);
  EXPECT_TRUE(bins[2].negative);
  ASSERT_EQ(clamped.size(), 2u);
  EXPECT_EQ(clamped[0].dim, 0);
  EXPECT_EQ(clamped[1].value, -9.0);
}

TEST(ActionBins, NanAndInfAreErrorsNamingTheDimension) {
  ActionBinTokenizer t;
  EXPECT_THROW_WITH(t.encode(std::vector<double>{0.1, std::nan(""), 0.0}), Error, "'dy' is NaN");
  EXPECT_THROW_WITH(t.encode(std::vector<double>{0.1, 0.0, std::numeric_limits<double>::infinity()}), Error, "'dyaw'");
  EXPECT_THROW_WITH(t.encode(std::vector<double>{0.1}), Error, "expected 3");
}

TEST(ActionBins, EncodeDecodeRoundTripsWithinOneBin) {
  ActionBinTokenizer t;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-2.4, 2.4);
  for (int k = 0; k < 2000; ++k) {
    std::vector<double> a{u(rng), u(rng), u(rng)};
    const auto back = t.decode(t.encode(a));
    for (int d = 0; d < 3; ++d) EXPECT_LT(std::fabs(back[d] - a[d]), 0.01 + 1e-12);
  }
}

TEST(ActionBins, LocalIdsAreABijection) {
  ActionBinConfig cfg;
  cfg.dims = {{"a", 0.05}, {"b", 0.1}};
  ActionBinTokenizer t(cfg);
  EXPECT_EQ(t.total_tokens(), 2 * 6 + 2 * 11);
  for (int id = 0; id < t.total_tokens(); ++id) EXPECT_EQ(t.local_id(t.bin_at(id)), id);
  EXPECT_THROW(t.bin_at(t.total_tokens()), Error);
  EXPECT_THROW(t.bin_at(-1), Error);
}

TEST(ActionBins, AnyNumberOfDimensionsForExampleAHumanoid) {
  ActionBinConfig cfg;
  cfg.dims.clear();
  for (int j = 0; j < 25; ++j) cfg.dims.push_back({"j" + std::to_string(j), 3.14});
  ActionBinTokenizer t(cfg);
  std::vector<double> q(25);
  for (int j = 0; j < 25; ++j) q[j] = -1.5 + 0.12 * j;
  const auto back = t.decode(t.encode(q));
  for (int j = 0; j < 25; ++j) EXPECT_NEAR(back[j], q[j], 0.01);
  EXPECT_EQ(t.token_text(t.bin_of(24, 1.38)), "<j24_pos_bin_138>");
}

TEST(ActionBins, ConfigJsonRoundTripAndValidation) {
  ActionBinConfig cfg;
  const auto back = ActionBinConfig::from_json(cfg.to_json(), "test");
  EXPECT_EQ(back.dims.size(), 3u);
  EXPECT_EQ(back.dims[2].name, "dyaw");
  EXPECT_DOUBLE_EQ(back.dims[2].range, 2.82);
  auto bad = cfg.to_json();
  bad["dims"][1]["name"] = "dx";
  EXPECT_THROW_WITH(ActionBinConfig::from_json(bad, "cfg.json"), Error, "duplicate action dimension 'dx'");
  bad = cfg.to_json();
  bad["bin_size"] = 0.0;
  EXPECT_THROW_WITH(ActionBinConfig::from_json(bad, "cfg.json"), Error, "bin_size");
  bad = cfg.to_json();
  bad["dims"][0].erase("range");
  EXPECT_THROW_WITH(ActionBinConfig::from_json(bad, "cfg.json"), Error, "cfg.json");
}

}  // namespace
}  // namespace uniwm::worldmodel
