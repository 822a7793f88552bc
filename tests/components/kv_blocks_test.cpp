#include "components/common/kv_blocks.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <random>

#include "../test_util.h"
#include "worldmodel/error.h"

namespace uniwm::components {
namespace {

using worldmodel::LayerKv;
using worldmodel::RowMatrix;

std::vector<LayerKv> layers(int tokens, int width) {
  std::mt19937 rng(3);
  std::normal_distribution<float> n;
  std::vector<LayerKv> out;
  for (int l : {0, 3, 5}) {
    LayerKv kv{l, RowMatrix(tokens, width), RowMatrix(tokens, width)};
    for (Eigen::Index i = 0; i < kv.k.size(); ++i) kv.k.data()[i] = n(rng), kv.v.data()[i] = n(rng);
    out.push_back(std::move(kv));
  }
  return out;
}

TEST(KvBlocks, ChunkedBlocksReassembleBitForBitInAnyOrder) {
  const auto in = layers(7, 16);
  auto blocks = to_blocks(in, {42, 9, 3, 100, 4}, 100);  // 7*16*4*2 = 896 bytes: 9 chunks per layer
  ASSERT_EQ(blocks.size(), 27u);
  EXPECT_EQ(blocks[0].chunks(), 9u);
  EXPECT_EQ(blocks[0].heads(), 4);
  EXPECT_EQ(blocks[0].head_dim(), 4);
  EXPECT_EQ(blocks[0].span_offset(), 100);
  std::reverse(blocks.begin(), blocks.end());
  std::shuffle(blocks.begin(), blocks.end(), std::mt19937(1));
  KvAssembler a;
  for (const auto& b : blocks) a.add(b);
  const auto out = a.take(42, 3, std::chrono::milliseconds(100));
  ASSERT_EQ(out.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(out[i].layer, in[i].layer);
    EXPECT_TRUE(out[i].k.cwiseEqual(in[i].k).all());
    EXPECT_TRUE(out[i].v.cwiseEqual(in[i].v).all());
  }
}

TEST(KvBlocks, HalfPrecisionHalvesTheBytesWithinRounding) {
  const auto in = layers(5, 8);
  KvBlockInfo info{1, 0, 0, 0, 2, uniwm::msg::DTYPE_F16};
  const auto blocks = to_blocks(in, info);
  EXPECT_EQ(blocks[0].total_bytes(), 5u * 8 * 2 * 2);
  KvAssembler a;
  for (const auto& b : blocks) a.add(b);
  const auto out = a.take(1, 3, std::chrono::milliseconds(100));
  EXPECT_LT((out[1].k - in[1].k).cwiseAbs().maxCoeff(), 4e-3f);
}

TEST(KvBlocks, InconsistentOrMissingBlocksAreErrorsNamingTheBlock) {
  auto blocks = to_blocks(layers(4, 8), {7, 0, 0, 0, 2}, 64);
  {
    KvAssembler a;
    auto bad = blocks;
    bad[1].total_bytes(bad[1].total_bytes() + 4);
    for (const auto& b : bad) a.add(b);
    test::expect_error_containing([&] { a.take(7, 3, std::chrono::milliseconds(100)); }, {"KV block 0", "request 7", "total_bytes"});
  }
  {
    KvAssembler a;
    for (std::size_t i = 1; i < blocks.size(); ++i) a.add(blocks[i]);
    test::expect_error_containing([&] { a.take(7, 3, std::chrono::milliseconds(50)); }, {"request 7", "in time"});
  }
  {
    KvAssembler a;
    auto nan = to_blocks([] {
      auto l = layers(4, 8);
      l[2].v(1, 1) = std::numeric_limits<float>::quiet_NaN();
      return l;
    }(), {8, 0, 0, 0, 2});
    for (const auto& b : nan) a.add(b);
    test::expect_error_containing([&] { a.take(8, 3, std::chrono::milliseconds(100)); }, {"layer 5", "NaN"});
  }
  {
    // A chunk offset near 2^64, where offset + size wraps past the block's end to a small number
    // (the fuzzer's find): refused, nothing written outside the block.
    KvAssembler a;
    auto wrapped = blocks;
    wrapped[1].chunk_offset(std::numeric_limits<std::uint64_t>::max() - wrapped[1].payload().size() + 5);
    for (const auto& b : wrapped) a.add(b);
    test::expect_error_containing([&] { a.take(7, 3, std::chrono::milliseconds(100)); }, {"KV block 0", "request 7", "runs past total_bytes"});
  }
  test::expect_error_containing([&] { to_blocks(layers(4, 8), {9, 0, 0, 0, 3}); }, {"layer 0", "not a multiple of 3 heads"});
}

TEST(KvBlocks, AbandonedRequestsAreEvictedSoMemoryStaysBounded) {
  KvAssembler a(4);
  for (std::uint64_t id = 1; id <= 10; ++id)
    for (const auto& b : to_blocks(layers(2, 4), {id, 0, 0, 0, 1})) a.add(b);
  EXPECT_THROW(a.take(1, 3, std::chrono::milliseconds(10)), uniwm::Error);  // evicted long ago
  EXPECT_EQ(a.take(10, 3, std::chrono::milliseconds(10)).size(), 3u);
}

// Hostile blocks: shapes past the server's bounds are refused without allocating them, and
// whatever they declare (a total of 2^64 bytes, 2^31 tokens) the assembler never throws.
TEST(KvBlocks, BlocksPastTheBoundsAreRefusedWithoutAllocating) {
  KvAssembler a;
  auto huge = to_blocks(layers(2, 4), {5, 0, 0, 0, 1})[0];
  huge.tokens(std::numeric_limits<std::int32_t>::max());
  huge.heads(1 << 20);
  huge.head_dim(1024);
  huge.total_bytes(2ull * 4 * huge.tokens() * huge.heads() * huge.head_dim());
  EXPECT_NO_THROW(a.add(huge));
  EXPECT_EQ(a.held_bytes(), 0u);
  test::expect_error_containing([&] { a.take(5, 3, std::chrono::milliseconds(10)); }, {"request 5", "bounds"});
  auto many = to_blocks(layers(2, 4), {6, 0, 0, 0, 1})[0];
  many.block_count(0xFFFFFFFFu);
  a.add(many);
  test::expect_error_containing([&] { a.take(6, 0xFFFFFFFFu, std::chrono::milliseconds(10)); }, {"request 6", "block_count"});
  // A chunk count past the block's elements (the fuzzer's 4e9 chunks of an 8-element block).
  auto chunky = to_blocks(layers(2, 4), {7, 0, 0, 0, 1})[0];
  chunky.chunks(0xFFFFFFFFu);
  a.add(chunky);
  EXPECT_EQ(a.held_bytes(), 0u);
  test::expect_error_containing([&] { a.take(7, 3, std::chrono::milliseconds(10)); }, {"request 7", "chunks 4294967295 exceed"});
}

// Past its byte budget the assembler drops the pending blocks of the client holding the most,
// so one client's flood cannot push out another's request.
TEST(KvBlocks, ABudgetFullOfOneClientsBlocksMakesRoomForAnothersRequest) {
  const auto one = to_blocks(layers(8, 16), {1, 0, 0, 0, 1});  // 3 blocks of 8 x 16 x 2 floats = 1 KiB each
  KvAssembler a(64, 6 * 1024);
  const std::uint64_t flood = std::uint64_t{7} << 32, valid = std::uint64_t{9} << 32;
  for (std::uint64_t r = 0; r < 3; ++r)
    for (auto b : one) b.request_id(flood + r), b.block_count(4), a.add(b);  // never complete: 4 blocks named, 3 sent
  EXPECT_LE(a.held_bytes(), 6u * 1024);
  for (auto b : one) b.request_id(valid), a.add(b);
  EXPECT_EQ(a.take(valid, 3, std::chrono::milliseconds(10)).size(), 3u);
  EXPECT_LE(a.held_bytes(), 6u * 1024);
  EXPECT_THROW(a.take(flood, 4, std::chrono::milliseconds(10)), uniwm::Error);  // the oldest of the flood went first
}

// Requests are told apart by sender and id: another participant's blocks under the same id
// (NaN here) neither spoil a request nor complete it.
TEST(KvBlocks, AnotherSendersBlocksUnderTheSameIdDoNotTouchARequest) {
  const std::uint64_t id = (std::uint64_t{3} << 32) + 1, mine = 11, rogue = 12;
  auto nan = to_blocks(layers(2, 4), {id, 0, 0, 0, 1});
  for (auto& b : nan) std::fill_n(reinterpret_cast<float*>(b.payload().data()), 2, std::numeric_limits<float>::quiet_NaN());
  KvAssembler a;
  for (const auto& b : nan) a.add(b, rogue);
  const auto good = to_blocks(layers(2, 4), {id, 0, 0, 0, 1});
  for (std::size_t i = 0; i + 1 < good.size(); ++i) a.add(good[i], mine);
  EXPECT_FALSE(a.ready(id, 3, mine));
  a.add(good.back(), mine);
  ASSERT_TRUE(a.ready(id, 3, mine));
  const auto out = a.take(id, 3, std::chrono::milliseconds(10), mine);
  EXPECT_TRUE(same_kv(out, layers(2, 4)));
  test::expect_error_containing([&] { a.take(id, 3, std::chrono::milliseconds(10), rogue); }, {"NaN"});
}

// Past max_pending, the oldest request of the sender with the most pending goes: a flood of
// requests whose blocks never complete cannot push out another client's older request.
TEST(KvBlocks, TooManyPendingRequestsCostTheBusiestSenderNotAnOlderClient) {
  KvAssembler a(8);
  const auto one = to_blocks(layers(2, 4), {1, 0, 0, 0, 1});
  const std::uint64_t valid = std::uint64_t{9} << 32, flood = std::uint64_t{7} << 32;
  for (std::size_t i = 0; i + 1 < one.size(); ++i) {
    auto b = one[i];
    b.request_id(valid);
    a.add(b, 1);
  }
  for (std::uint64_t r = 0; r < 100; ++r)
    for (auto b : one) b.request_id(flood + r), b.block_count(4), a.add(b, 2);  // 4 blocks named, 3 sent
  EXPECT_LE(a.pending(), 8u);
  auto last = one.back();
  last.request_id(valid);
  a.add(last, 1);
  EXPECT_EQ(a.take(valid, 3, std::chrono::milliseconds(10), 1).size(), 3u);
}

}  // namespace
}  // namespace uniwm::components
