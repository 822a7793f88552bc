#include "worldmodel/vocabulary.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <set>

#include "../test_util.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

TEST(Vocabulary, ComposeGivesDisjointSegmentsCoveringTheIdSpace) {
  const auto v = Vocabulary::compose(500, 1024);
  const int actions = ActionBinTokenizer().total_tokens();
  EXPECT_EQ(v.size(), 7 + 500 + 1024 + actions);
  std::set<int> seen;
  for (int id = 0; id < v.size(); ++id) {
    EXPECT_NE(v.kind(id), TokenKind::Unused) << id;
    seen.insert(id);
  }
  EXPECT_EQ(v.kind(v.bos()), TokenKind::Special);
  EXPECT_EQ(v.kind(v.stop()), TokenKind::Special);
  EXPECT_EQ(v.kind(v.text_token(0)), TokenKind::Text);
  EXPECT_EQ(v.kind(v.image_token(1023)), TokenKind::Image);
  EXPECT_EQ(v.image_code(v.image_token(17)), 17);
  EXPECT_EQ(v.text_id(v.text_token(499)), 499);
  const ActionBin bin{2, true, 282};
  EXPECT_EQ(v.action_bin(v.action_token(bin)), bin);
  EXPECT_EQ(v.describe(v.action_token(bin)), "<dyaw_neg_bin_282>");
  EXPECT_EQ(v.describe(v.begin_image()), "<boi>");
  EXPECT_EQ(v.describe(v.image_token(5)), "img:5");
  // Each action dimension's bins are one contiguous range.
  const Segment dy = v.action_dim(1);
  EXPECT_EQ(dy.size, 2 * 247);
  EXPECT_EQ(v.action_bin(dy.offset).dim, 1);
  EXPECT_EQ(v.action_bin(dy.offset + dy.size - 1).dim, 1);
}

TEST(Vocabulary, JsonRoundTripThroughAFile) {
  test::TempDir dir;
  ActionBinConfig cfg;
  cfg.dims = {{"dx", 1.0}, {"dyaw", 0.5}};
  const auto v = Vocabulary::compose(300, 64, cfg);
  v.save(dir / Vocabulary::kFileName);
  const auto back = Vocabulary::load(dir / Vocabulary::kFileName);
  EXPECT_EQ(back.to_json(), v.to_json());
  EXPECT_EQ(back.size(), v.size());
  EXPECT_EQ(back.actions().config().dims[1].name, "dyaw");
  EXPECT_EQ(back.stop(), v.stop());
}

TEST(Vocabulary, RejectsBrokenLayouts) {
  const auto good = Vocabulary::compose(10, 10).to_json();
  auto j = good;
  j["image"]["offset"] = 10;  // overlaps text [7, 17)
  EXPECT_THROW_WITH(Vocabulary::from_json(j, "v.json"), Error, "overlap");
  j = good;
  j["size"] = 20;
  EXPECT_THROW_WITH(Vocabulary::from_json(j, "v.json"), Error, "outside the vocabulary");
  j = good;
  j["special"].erase("<boi>");
  EXPECT_THROW_WITH(Vocabulary::from_json(j, "v.json"), Error, "'<boi>' is missing");
  j = good;
  j["special"].erase("<stop>");  // optional: the official UniWM model says Stop in text
  EXPECT_FALSE(Vocabulary::from_json(j, "v.json").has_stop());
  EXPECT_TRUE(Vocabulary::from_json(good, "v.json").has_stop());
  j = good;
  j["action"]["size"] = 3;
  EXPECT_THROW_WITH(Vocabulary::from_json(j, "v.json"), Error, "action.size");
  j = good;
  j.erase("text");
  EXPECT_THROW_WITH(Vocabulary::from_json(j, "v.json"), Error, "v.json");
  test::TempDir dir;
  test::write_bytes(dir / "bad.json", "{ not json");
  EXPECT_THROW_WITH(Vocabulary::load(dir / "bad.json"), Error, "bad.json");
}

TEST(Vocabulary, UnknownIdsAreErrors) {
  const auto v = Vocabulary::compose(10, 10);
  EXPECT_THROW_WITH(v.check(v.size(), "prompt"), Error, "prompt: token id");
  EXPECT_THROW_WITH(v.check(-1, "prompt"), Error, "outside the vocabulary");
  EXPECT_THROW(v.image_code(v.bos()), Error);
  EXPECT_THROW(v.action_bin(v.image_token(0)), Error);
  EXPECT_THROW(v.text_token(10), Error);
  EXPECT_THROW(v.special("<nope>"), Error);
}

}  // namespace
}  // namespace uniwm::worldmodel
