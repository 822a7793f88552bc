// Prefix reuse: a prompt run after another under the same handle takes the K/V of the prefix
// they share and runs only the rest, and its logits are bit-identical to running it whole, for
// owned F32 weights, mapped BF16 weights in F32 and in BF16 products, and int8 weights; memory
// limits what is reused to the positions before its query span; a run that fails leaves nothing
// stale; an unknown handle reuses nothing.
#include "worldmodel/prefix_cache.h"

#include <gtest/gtest.h>

#include "../test_util.h"
#include "worldmodel/quantize_folder.h"
#include "worldmodel/transformer.h"

namespace uniwm::worldmodel {
namespace {

ModelConfig small_config() {
  ModelConfig c;
  c.vocab_size = 97;
  c.hidden_size = 64;
  c.intermediate_size = 88;
  c.num_hidden_layers = 3;
  c.num_attention_heads = 4;
  c.num_key_value_heads = 2;
  c.max_position_embeddings = 1024;
  return c;
}

std::vector<int> tokens(int n, int seed) {
  std::vector<int> t(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) t[static_cast<std::size_t>(i)] = (i * 31 + seed * 17 + 3) % 97;
  return t;
}

// `prompt` run whole in a fresh cache: the reference.
RowMatrix whole(const Transformer& tf, std::span<const int> prompt, const AttentionMemory* memory = nullptr) {
  KvCache cache(tf.config(), static_cast<int>(prompt.size()));
  return tf.forward(prompt, cache, memory, false);
}

// `prompt` through the prefix cache: the logits of the positions run (the last rows of the whole).
RowMatrix reusing(PrefixCache& cache, std::uint64_t handle, const Transformer& tf, std::span<const int> prompt,
                  const AttentionMemory* memory = nullptr) {
  const auto lease = cache.acquire(handle, tf.config(), prompt, memory, static_cast<int>(prompt.size()) + 4);
  RowMatrix logits = tf.forward(prompt.subspan(static_cast<std::size_t>(lease.reused())), lease.cache(), memory, false);
  cache.keep(lease, prompt, memory);
  return logits;
}

void expect_reuse_is_exact(const Model& model, const std::string& what) {
  const Transformer tf(model);
  PrefixCache cache;
  std::vector<int> a = tokens(300, 1), b(a.begin(), a.begin() + 200);
  for (int t : tokens(150, 2)) b.push_back(t);
  reusing(cache, 7, tf, a);
  EXPECT_EQ(cache.last_reused(), 0) << what << ": nothing held yet";
  const RowMatrix got = reusing(cache, 7, tf, b);
  ASSERT_EQ(cache.last_reused(), 192) << what << ": 200 shared, resumed on the attention block boundary below (16s)";
  const RowMatrix want = whole(tf, b);
  EXPECT_TRUE(got.cwiseEqual(want.bottomRows(got.rows())).all()) << what << ": reused logits differ from the whole prompt's";
  // A prompt that only adds a few tokens still runs kMinRunTokens of them.
  std::vector<int> c = b;
  c.push_back(5);
  const RowMatrix few = reusing(cache, 7, tf, c);
  EXPECT_EQ(cache.last_reused(), 336) << what << ": 351 tokens, 8 of them run at least, from a block boundary";
  EXPECT_TRUE(few.cwiseEqual(whole(tf, c).bottomRows(few.rows())).all()) << what;
}

TEST(PrefixCache, ReusedPrefixesGiveTheWholePromptsLogitsBitForBit) {
  set_num_threads(2);
  const Model owned = Model::random(small_config(), 3, 0.2f);
  expect_reuse_is_exact(owned, "owned F32");
  test::TempDir dir;
  owned.save(dir / "bf16", DType::BF16, 0);
  Model bf16 = Model::load(dir / "bf16", WeightStorage::Mapped);
  expect_reuse_is_exact(bf16, "mapped BF16, F32 products");
  bf16.set_matmul_precision(MatmulPrecision::BF16);
  expect_reuse_is_exact(bf16, "mapped BF16, BF16 products");
  owned.save(dir / "f32", DType::F32, 0);
  quantize_folder(dir / "f32", dir / "int8", DType::I8);
  const Model int8 = Model::load(dir / "int8", WeightStorage::Mapped);
  expect_reuse_is_exact(int8, "mapped int8");
}

TEST(PrefixCache, MemoryLimitsReuseToThePositionsBeforeItsQuerySpan) {
  const Model model = Model::random(small_config(), 5, 0.2f);
  const Transformer tf(model);
  const ModelConfig& c = model.config();
  AttentionMemory memory;
  memory.layers.push_back({1, RowMatrix::Random(12, c.kv_dim()), RowMatrix::Random(12, c.kv_dim())});
  memory.query_begin = 120;
  memory.query_end = 180;
  const std::vector<int> a = tokens(250, 4);
  std::vector<int> b = a;
  b[240] = (b[240] + 1) % 97;
  PrefixCache cache;
  reusing(cache, 1, tf, a, &memory);
  EXPECT_EQ(cache.held_positions(), 112) << "the slot keeps only the positions a later prompt may reuse";
  const RowMatrix got = reusing(cache, 1, tf, b, &memory);
  EXPECT_EQ(cache.last_reused(), 112) << "positions from the query span (120) on attended to memory";
  EXPECT_TRUE(got.cwiseEqual(whole(tf, b, &memory).bottomRows(got.rows())).all());
  // Without memory now, still only the 120 computed without it before.
  const RowMatrix plain = reusing(cache, 1, tf, b);
  EXPECT_EQ(cache.last_reused(), 112);
  EXPECT_TRUE(plain.cwiseEqual(whole(tf, b).bottomRows(plain.rows())).all());
  // The published code's arithmetic reuses nothing.
  AttentionMemory quirks = memory;
  quirks.replace_queries = quirks.published_quirks = true;
  EXPECT_EQ(memory_free_positions(&quirks), 0);
  EXPECT_EQ(memory_free_positions(nullptr), std::numeric_limits<int>::max());
}

TEST(PrefixCache, AFailedRunLeavesNothingStaleAndUnknownHandlesReuseNothing) {
  const Model model = Model::random(small_config(), 9, 0.2f);
  const Transformer tf(model);
  const std::vector<int> a = tokens(200, 6);
  std::vector<int> b(a.begin(), a.begin() + 100);
  for (int t : tokens(60, 8)) b.push_back(t);
  PrefixCache cache(2);
  reusing(cache, 1, tf, a);
  // b is acquired but its run "fails" (no forward, no keep): the handle holds a's first 100.
  cache.acquire(1, tf.config(), b, nullptr, 200);
  EXPECT_EQ(cache.last_reused(), 96);
  const RowMatrix again = reusing(cache, 1, tf, a);
  EXPECT_EQ(cache.last_reused(), 96);
  EXPECT_TRUE(again.cwiseEqual(whole(tf, a).bottomRows(again.rows())).all());
  // Another handle (a restarted backbone's view of an old one) holds nothing; handle 0 keeps nothing.
  reusing(cache, 2, tf, a);
  EXPECT_EQ(cache.last_reused(), 0);
  reusing(cache, kNoPrefixHandle, tf, a);
  reusing(cache, kNoPrefixHandle, tf, a);
  EXPECT_EQ(cache.last_reused(), 0);
  // Two handles are kept: a third evicts the least recently used (1).
  reusing(cache, 3, tf, a);
  reusing(cache, 1, tf, a);
  EXPECT_EQ(cache.last_reused(), 0) << "handle 1 was evicted";
  reusing(cache, 3, tf, a);
  EXPECT_EQ(cache.last_reused(), 192) << "200 tokens: the last block boundary with 8 to run";
  cache.release(3);
  reusing(cache, 3, tf, a);
  EXPECT_EQ(cache.last_reused(), 0) << "released";
}

// An episode alternates kinds of prompt (action, view) that share little with each other: each
// kind keeps its own slot, so both keep reusing their own predecessors.
TEST(PrefixCache, AlternatingKindsOfPromptEachReuseTheirOwnPredecessor) {
  const Model model = Model::random(small_config(), 13, 0.2f);
  const Transformer tf(model);
  auto kind = [](int first, int step) {
    std::vector<int> p = tokens(200, first);  // the kind's fixed part
    for (int t : tokens(40, 100 + step)) p.push_back(t);
    return p;
  };
  PrefixCache cache;
  for (int step = 0; step < 3; ++step) {
    for (int k : {1, 2}) {
      const auto prompt = kind(k, step);
      const RowMatrix got = reusing(cache, 5, tf, prompt);
      EXPECT_EQ(cache.last_reused(), step == 0 ? 0 : 192) << "kind " << k << " step " << step;
      EXPECT_TRUE(got.cwiseEqual(whole(tf, prompt).bottomRows(got.rows())).all());
    }
  }
}

}  // namespace
}  // namespace uniwm::worldmodel
