#include "recording/mcap.h"

#include <gtest/gtest.h>

#include "../test_util.h"
#include "worldmodel/error.h"

namespace uniwm::recording {
namespace {

void write_sample(const std::filesystem::path& p) {
  McapWriter w(p, "test");
  const auto s = w.add_schema("uniwm::msg::KvBlock", "omgidl", "module uniwm { };");
  const auto c = w.add_channel(s, "rq/uniwm/backboneKv", "cdr", {{"dds_type", "uniwm::msg::KvBlock"}});
  for (std::uint32_t i = 0; i < 3; ++i) w.write({c, i + 1, 1000 + i, 900 + i, {0, 1, 0, 0, static_cast<std::uint8_t>(i)}});
  w.close();
}

TEST(Mcap, WrittenFileReadsBackRecordForRecord) {
  test::TempDir dir;
  const auto p = dir / "a.mcap";
  write_sample(p);
  const std::string bytes = test::read_bytes(p);
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x89MCAP0\r\n", 8));
  EXPECT_EQ(bytes.substr(bytes.size() - 8), std::string("\x89MCAP0\r\n", 8));
  const McapFile f = read_mcap(p);
  EXPECT_EQ(f.library, "test");
  ASSERT_EQ(f.schemas.size(), 1u);
  EXPECT_EQ(f.schemas.begin()->second.encoding, "omgidl");
  ASSERT_EQ(f.channels.size(), 1u);
  EXPECT_EQ(f.channels.begin()->second.metadata.at("dds_type"), "uniwm::msg::KvBlock");
  ASSERT_EQ(f.messages.size(), 3u);
  EXPECT_EQ(f.messages[2].log_time, 1002u);
  EXPECT_EQ(f.messages[2].publish_time, 902u);
  EXPECT_EQ(f.messages[2].data.back(), 2);
}

TEST(Mcap, TruncatedOrForeignFilesAreErrorsNamingTheOffset) {
  test::TempDir dir;
  const auto p = dir / "a.mcap";
  write_sample(p);
  const std::string bytes = test::read_bytes(p);
  test::write_bytes(dir / "cut.mcap", bytes.substr(0, bytes.size() - 40));
  test::expect_error_containing([&] { read_mcap(dir / "cut.mcap"); }, {"cut.mcap", "truncated"});
  test::write_bytes(dir / "mid.mcap", bytes.substr(0, 60));
  test::expect_error_containing([&] { read_mcap(dir / "mid.mcap"); }, {"mid.mcap", "offset"});
  test::write_bytes(dir / "x.mcap", "not an mcap file at all, just text");
  test::expect_error_containing([&] { read_mcap(dir / "x.mcap"); }, {"x.mcap", "magic"});
}

// A recorder killed mid-write leaves the file cut anywhere: read as MayBeCut, every cut point
// after the Header gives exactly the messages whose records are whole, and says where it stopped.
TEST(Mcap, ACutRecordingReadsUpToItsLastWholeRecordAtEveryCutPoint) {
  test::TempDir dir;
  const auto p = dir / "a.mcap";
  write_sample(p);
  const std::string bytes = test::read_bytes(p);
  const McapFile whole = read_mcap(p, McapEnd::MayBeCut);
  EXPECT_TRUE(whole.cut.empty()) << whole.cut;
  std::size_t header_end = 0, seen = 0;
  for (std::size_t size = 8; size < bytes.size(); ++size) {
    test::write_bytes(dir / "cut.mcap", bytes.substr(0, size));
    McapFile f;
    try {
      f = read_mcap(dir / "cut.mcap", McapEnd::MayBeCut);
    } catch (const uniwm::Error& e) {
      EXPECT_EQ(header_end, 0u) << "cut at " << size << " after the Header was readable: " << e.what();
      continue;
    }
    if (!header_end) header_end = size;
    EXPECT_FALSE(f.cut.empty()) << size;
    EXPECT_LE(f.cut_at, size);
    EXPECT_NE(f.cut.find("cut.mcap"), std::string::npos) << f.cut;
    EXPECT_GE(f.messages.size(), seen) << "fewer messages at a later cut " << size;
    seen = f.messages.size();
    for (std::size_t i = 0; i < f.messages.size(); ++i) EXPECT_EQ(f.messages[i].data, whole.messages[i].data);
  }
  EXPECT_GT(header_end, 0u);
  EXPECT_EQ(seen, whole.messages.size());  // cut only in DataEnd/Footer: every message is there
}

// A restarted logger records into the same folder: what its predecessor wrote must stay.
TEST(Mcap, AnExistingRecordingIsNeverOverwrittenAndTheNextFreeNameIsTaken) {
  test::TempDir dir;
  EXPECT_EQ(next_free_recording(dir.path(), "uniwm"), dir / "uniwm.mcap");
  write_sample(dir / "uniwm.mcap");
  const std::string first = test::read_bytes(dir / "uniwm.mcap");
  test::expect_error_containing([&] { McapWriter w(dir / "uniwm.mcap"); }, {"uniwm.mcap", "never overwritten"});
  EXPECT_EQ(test::read_bytes(dir / "uniwm.mcap"), first);
  const auto second = next_free_recording(dir.path(), "uniwm");
  EXPECT_EQ(second, dir / "uniwm-1.mcap");
  write_sample(second);
  EXPECT_EQ(next_free_recording(dir.path(), "uniwm"), dir / "uniwm-2.mcap");
  EXPECT_EQ(read_mcap(dir / "uniwm.mcap").messages.size(), 3u);
  EXPECT_EQ(read_mcap(second).messages.size(), 3u);
}

}  // namespace
}  // namespace uniwm::recording
