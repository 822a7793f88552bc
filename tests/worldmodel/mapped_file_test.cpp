#include "worldmodel/mapped_file.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>

#include "../test_util.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

// The VmFlags line of the mapping that holds `address` in /proc/self/smaps ("hg": advised
// for transparent huge pages).
std::string vm_flags_of(const void* address) {
  std::ifstream smaps("/proc/self/smaps");
  const auto at = reinterpret_cast<std::uintptr_t>(address);
  bool inside = false;
  for (std::string line; std::getline(smaps, line);) {
    std::uintptr_t begin = 0, end = 0;
    char dash = 0;
    std::istringstream range(line);
    if (range >> std::hex >> begin >> dash >> end && dash == '-' && line.find(':') > line.find(' ')) inside = at >= begin && at < end;
    if (inside && line.rfind("VmFlags:", 0) == 0) return line;
  }
  return {};
}

// A file a little over two huge pages, no multiple of any page size.
std::string pattern_bytes() {
  std::string bytes((std::size_t{5} << 20) + 3, '\0');
  for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<char>((i * 2654435761u) >> 13);
  return bytes;
}

TEST(MappedFile, AResidentCopyHoldsTheFilesBytesInMemoryAdvisedForHugePages) {
  test::TempDir dir;
  const std::string bytes = pattern_bytes();
  test::write_bytes(dir / "weights.bin", bytes);
  const MappedFile mapped(dir / "weights.bin");
  const MappedFile resident(dir / "weights.bin", FileResidency::HugePages);
  EXPECT_EQ(mapped.residency(), FileResidency::PageCache);
  EXPECT_EQ(resident.residency(), FileResidency::HugePages);
  ASSERT_EQ(resident.size(), bytes.size());
  ASSERT_EQ(mapped.size(), bytes.size());
  EXPECT_EQ(std::memcmp(resident.bytes().data(), bytes.data(), bytes.size()), 0);
  EXPECT_EQ(std::memcmp(mapped.bytes().data(), bytes.data(), bytes.size()), 0);
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(resident.bytes().data()) % (std::uintptr_t{2} << 20), 0u) << "starts on a huge page";
  EXPECT_NE(vm_flags_of(resident.bytes().data()).find(" hg"), std::string::npos) << vm_flags_of(resident.bytes().data());
  EXPECT_EQ(vm_flags_of(resident.bytes().data()).find(" wr"), std::string::npos) << "read-only once copied";
}

TEST(MappedFile, MovesKeepTheBytesAndEmptyFilesHoldNone) {
  test::TempDir dir;
  const std::string bytes = pattern_bytes();
  test::write_bytes(dir / "weights.bin", bytes);
  test::write_bytes(dir / "empty.bin", "");
  for (const auto residency : {FileResidency::PageCache, FileResidency::HugePages}) {
    MappedFile a(dir / "weights.bin", residency);
    MappedFile b(std::move(a));
    EXPECT_EQ(a.size(), 0u);
    ASSERT_EQ(b.size(), bytes.size());
    MappedFile c;
    c = std::move(b);
    EXPECT_EQ(std::memcmp(c.bytes().data(), bytes.data(), bytes.size()), 0);
    EXPECT_EQ(MappedFile(dir / "empty.bin", residency).size(), 0u);
  }
}

TEST(MappedFile, ErrorsNameTheFile) {
  test::TempDir dir;
  for (const auto residency : {FileResidency::PageCache, FileResidency::HugePages}) {
    EXPECT_THROW_WITH(MappedFile(dir / "absent.safetensors", residency), Error, "absent.safetensors: cannot open");
    EXPECT_THROW_WITH(MappedFile(dir.path(), residency), Error, "not a regular file");
  }
}

}  // namespace
}  // namespace uniwm::worldmodel
