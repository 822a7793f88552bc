#include "memory/memory_log.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <set>

#include "../test_util.h"
#include "log_damage.h"
#include "worldmodel/error.h"

namespace uniwm::memory {
namespace {

IntraStepMemory entry(int step, float base, int layers = 2, int rows = 3, int cols = 4) {
  IntraStepMemory e;
  e.step = step;
  for (int l = 0; l < layers; ++l) {
    LayerKv kv;
    kv.layer = 2 * l;
    kv.k = RowMatrix::Constant(rows, cols, base + l);
    kv.v = RowMatrix::Constant(rows, cols, -base - l);
    kv.k(0, 0) = base * 1.000001f + 0.1234567f;  // a value that must survive bit for bit
    e.layers.push_back(std::move(kv));
  }
  return e;
}

void expect_same(const IntraStepMemory& a, const IntraStepMemory& b) {
  ASSERT_EQ(a.step, b.step);
  ASSERT_EQ(a.layers.size(), b.layers.size());
  for (std::size_t i = 0; i < a.layers.size(); ++i) {
    EXPECT_EQ(a.layers[i].layer, b.layers[i].layer);
    EXPECT_TRUE(a.layers[i].k.cwiseEqual(b.layers[i].k).all());
    EXPECT_TRUE(a.layers[i].v.cwiseEqual(b.layers[i].v).all());
  }
}

TEST(MemoryLog, ReopenRecoversEveryAppendedEntryBitForBit) {
  test::TempDir dir;
  const auto path = dir / "memory.log";
  {
    MemoryLog log(path);
    log.append(7, entry(0, 1.5f));
    log.append(7, entry(1, 2.5f));
    log.append(9, entry(0, 3.5f));
  }
  MemoryLog log(path);
  EXPECT_EQ(log.recovery().entries, 3u);
  EXPECT_EQ(log.recovery().torn_bytes, 0u);
  ASSERT_EQ(log.bank(7).size(), 2u);
  expect_same(log.bank(7).entries()[1], entry(1, 2.5f));
  expect_same(log.bank(9).entries()[0], entry(0, 3.5f));
  EXPECT_EQ(log.bank(1234).size(), 0u);
  EXPECT_FALSE(log.knows(1234));
}

TEST(MemoryLog, ResetStartsTheEpisodeAfreshAndSurvivesReopen) {
  test::TempDir dir;
  const auto path = dir / "memory.log";
  {
    MemoryLog log(path);
    log.append(1, entry(0, 1));
    log.append(2, entry(0, 2));
    log.reset(1);
    log.append(1, entry(0, 5));
  }
  MemoryLog log(path);
  EXPECT_EQ(log.recovery().resets, 1u);
  ASSERT_EQ(log.bank(1).size(), 1u);
  expect_same(log.bank(1).entries()[0], entry(0, 5));
  EXPECT_EQ(log.bank(2).size(), 1u);
}

TEST(MemoryLog, ReissuedRequestIdsAreAppliedOnceEvenAfterReopen) {
  test::TempDir dir;
  const auto path = dir / "memory.log";
  {
    MemoryLog log(path);
    log.reset(4, 100);
    log.append(4, entry(0, 1), 101);
    log.append(4, entry(0, 1), 101);  // the same request again: no second entry
    EXPECT_EQ(log.bank(4).size(), 1u);
  }
  MemoryLog log(path);
  EXPECT_TRUE(log.applied(101));
  EXPECT_FALSE(log.applied(0));
  log.append(4, entry(0, 1), 101);  // re-issued after a restart
  log.reset(4, 100);                // a stale reset must not wipe the bank
  EXPECT_EQ(log.bank(4).size(), 1u);
  log.append(4, entry(1, 2), 102);
  EXPECT_EQ(log.bank(4).size(), 2u);
}

TEST(MemoryLog, TornFinalRecordIsCutOffAndAppendingContinues) {
  test::TempDir dir;
  const auto path = dir / "memory.log";
  {
    MemoryLog log(path);
    log.append(1, entry(0, 1));
    log.append(1, entry(1, 2));
  }
  const std::string full = test::read_bytes(path);
  for (std::size_t cut : {std::size_t{5}, full.size() / 2 - 3}) {
    test::write_bytes(path, full.substr(0, full.size() - cut));
    MemoryLog log(path);
    EXPECT_EQ(log.bank(1).size(), 1u) << "cut " << cut;
    EXPECT_GT(log.recovery().torn_bytes, 0u);
    EXPECT_EQ(std::filesystem::file_size(path), full.size() / 2);  // both records have the same size
  }
  {
    MemoryLog log(path);
    log.append(1, entry(1, 3));
  }
  MemoryLog log(path);
  ASSERT_EQ(log.bank(1).size(), 2u);
  expect_same(log.bank(1).entries()[1], entry(1, 3));
}

TEST(MemoryLog, DamageBeforeTheEndIsSkippedAndReportedAndTheFileKeptAsItIs) {
  test::TempDir dir;
  const auto path = dir / "memory.log";
  {
    MemoryLog log(path);
    log.append(1, entry(0, 1));
    log.append(1, entry(1, 2));
    log.append(2, entry(0, 5));
  }
  std::string bytes = test::read_bytes(path);
  bytes[40] ^= 0x5A;  // inside the first record's payload
  test::write_bytes(path, bytes);
  {
    MemoryLog log(path);
    ASSERT_EQ(log.recovery().damaged.size(), 1u);
    EXPECT_EQ(log.recovery().damaged[0].offset, 0u);
    EXPECT_EQ(log.recovery().damaged[0].bytes, bytes.size() / 3);  // the three records have the same size
    EXPECT_NE(log.recovery().damaged[0].reason.find("checksum"), std::string::npos) << log.recovery().damaged[0].reason;
    EXPECT_NE(log.recovery().summary("memory.log").find("damaged"), std::string::npos);
    ASSERT_EQ(log.bank(1).size(), 1u);
    expect_same(log.bank(1).entries()[0], entry(1, 2));
    ASSERT_EQ(log.bank(2).size(), 1u);
    EXPECT_EQ(test::read_bytes(path), bytes) << "the damaged bytes are kept";
    log.append(1, entry(2, 3));
  }
  MemoryLog log(path);
  EXPECT_EQ(log.recovery().damaged.size(), 1u);
  ASSERT_EQ(log.bank(1).size(), 2u);
  expect_same(log.bank(1).entries()[1], entry(2, 3));
}

// A short version of tools/memory_log_campaign's corruption runs: bits flipped and the file cut
// at random places in copies of one log; the store opens every time, keeps every record whose
// bytes are intact, and accounts for every other one as damaged or torn.
TEST(MemoryLog, RandomFlipsAndCutsLoseOnlyTheRecordsTheyTouch) {
  test::TempDir dir;
  const auto path = dir / "memory.log";
  std::vector<std::uint64_t> ends;  // each record's end offset
  {
    MemoryLog log(path);
    for (int step = 0; step < 12; ++step) {
      log.append(1 + step % 3, entry(step / 3, float(step), 1 + step % 3 % 2, 2 + step / 3 % 2));  // layers per episode, rows per step
      ends.push_back(std::filesystem::file_size(path));
    }
  }
  const std::string clean = test::read_bytes(path);
  std::mt19937 rng(3);
  for (int trial = 0; trial < 200; ++trial) {
    std::string bytes = clean;
    const std::set<std::size_t> touched = test::damage_log_bytes(bytes, ends, rng, trial, 4);
    test::write_bytes(path, bytes);
    std::size_t entries = 0;
    ASSERT_NO_THROW({
      MemoryLog log(path);
      entries = log.recovery().entries;
      const bool reported = !log.recovery().damaged.empty() || log.recovery().torn_bytes > 0 || !log.recovery().skipped.empty();
      // A cut exactly between two records leaves nothing to notice.
      const bool clean_cut = trial % 2 == 1 && (bytes.empty() || std::binary_search(ends.begin(), ends.end(), bytes.size()));
      EXPECT_TRUE(touched.empty() || clean_cut || reported) << "trial " << trial;
    }) << "trial " << trial;
    EXPECT_GE(entries, ends.size() - touched.size()) << "trial " << trial << ": an intact record was lost";
  }
}

TEST(MemoryLog, ForeignFileIsRejectedByMagic) {
  test::TempDir dir;
  const auto path = dir / "notes.txt";
  test::write_bytes(path, "this is not a memory log, just some text of some length");
  test::expect_error_containing([&] { MemoryLog log(path); }, {"notes.txt", "magic"});
  EXPECT_EQ(test::read_bytes(path), "this is not a memory log, just some text of some length");
}

TEST(MemoryLog, InvalidEntriesAreRejectedAndNothingIsStored) {
  test::TempDir dir;
  const auto path = dir / "memory.log";
  MemoryLog log(path);
  log.append(1, entry(0, 1));
  const auto size = std::filesystem::file_size(path);
  IntraStepMemory nan = entry(1, 2);
  nan.layers[1].v(2, 3) = std::numeric_limits<float>::quiet_NaN();
  test::expect_error_containing([&] { log.append(1, nan); }, {"layer 2", "V", "NaN"});
  IntraStepMemory shapes = entry(1, 2);
  shapes.layers[0].v = RowMatrix::Zero(2, 4);
  test::expect_error_containing([&] { log.append(1, shapes); }, {"layer 0", "shapes"});
  test::expect_error_containing([&] { log.append(1, entry(1, 2, 1)); }, {"1 layers", "2"});
  test::expect_error_containing([&] { log.append(1, entry(1, 2, 2, 3, 8)); }, {"width"});
  EXPECT_EQ(std::filesystem::file_size(path), size);
  EXPECT_EQ(log.bank(1).size(), 1u);
  MemoryLog again(dir / "other.log");
  EXPECT_EQ(again.episodes(), 0u);
}

// Two planners that derive the same episode id append its step 1 twice. The second append
// must be refused before it is written: once it was fsync'ed and then rejected by the bank, and
// every restart of the store failed on it ("step 1 appended after step 1").
TEST(MemoryLog, AStepAppendedTwiceIsRefusedBeforeItIsWrittenAndTheStoreStillOpens) {
  test::TempDir dir;
  const auto path = dir / "memory.log";
  {
    MemoryLog log(path);
    log.append(5, entry(0, 1));
    log.append(5, entry(1, 2));
    const auto size = std::filesystem::file_size(path);
    test::expect_error_containing([&] { log.append(5, entry(1, 3), 77); }, {"step 1", "after step 1"});
    EXPECT_EQ(std::filesystem::file_size(path), size) << "the refused append reached the file";
    EXPECT_FALSE(log.applied(77));
    log.append(5, entry(2, 4));
  }
  MemoryLog again(path);
  EXPECT_EQ(again.recovery().entries, 3u);
  EXPECT_TRUE(again.recovery().skipped.empty());
  ASSERT_EQ(again.bank(5).size(), 3u);
  expect_same(again.bank(5).entries()[2], entry(2, 4));
}

// A log written by a version that validated less holds an intact record the bank cannot take
// (the duplicated step above). Replay keeps every record before and after it, reports it with
// its offset and episode, and the store starts.
TEST(MemoryLog, ReplaySkipsAnIntactRecordItCannotApplyReportsItAndKeepsTheRest) {
  test::TempDir dir;
  const auto path = dir / "memory.log";
  std::uint64_t step1_at = 0, step1_end = 0;
  {
    MemoryLog log(path);
    log.append(5, entry(0, 1));
    step1_at = std::filesystem::file_size(path);
    log.append(5, entry(1, 2), 41);
    step1_end = std::filesystem::file_size(path);
  }
  // Today's bug as bytes: the step-1 record once more (CRC intact), then more appends.
  const std::string bytes = test::read_bytes(path);
  test::write_bytes(path, bytes + bytes.substr(step1_at, step1_end - step1_at));
  {
    MemoryLog log(path);
    ASSERT_EQ(log.recovery().skipped.size(), 1u);
    EXPECT_EQ(log.recovery().skipped[0].offset, step1_end);
    for (const char* part : {"offset", "episode 5", "step 1 appended after step 1"})
      EXPECT_NE(log.recovery().skipped[0].reason.find(part), std::string::npos) << log.recovery().skipped[0].reason;
    EXPECT_NE(log.recovery().summary("memory.log").find("skipped 1 record"), std::string::npos);
    EXPECT_EQ(log.bank(5).size(), 2u);
    EXPECT_TRUE(log.applied(41));
    log.append(5, entry(2, 3));
    log.append(6, entry(0, 4));
  }
  MemoryLog again(path);
  EXPECT_EQ(again.recovery().entries, 4u);
  EXPECT_EQ(again.recovery().skipped.size(), 1u);
  EXPECT_EQ(again.bank(5).size(), 3u);
  EXPECT_EQ(again.bank(6).size(), 1u);
  EXPECT_GE(std::filesystem::file_size(path), bytes.size() + (step1_end - step1_at)) << "replay dropped bytes";
}

}  // namespace
}  // namespace uniwm::memory
