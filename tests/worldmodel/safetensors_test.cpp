#include "worldmodel/safetensors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>

#include "../test_util.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

using test::TempDir;

std::string header_file(const std::string& header, const std::string& data) {
  std::string out(8, '\0');
  std::uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((n >> (8 * i)) & 0xff);
  return out + header + data;
}

TEST(Safetensors, RoundTripsEveryDtypeAndMetadata) {
  TempDir dir;
  SafetensorsWriter w;
  const std::vector<float> f{1.0f, -2.5f, 3.25f, 0.0f, 1e-3f, 65504.0f};
  const std::vector<std::int32_t> i32{1, -2, 3, 2147483647};
  const std::vector<std::int64_t> i64{-9000000000000LL, 7};
  const std::vector<std::uint8_t> u8{0, 128, 255};
  w.add_f32("a.f32", {2, 3}, f);
  w.add_f32("b.f16", {6}, f, DType::F16);
  w.add_f32("c.bf16", {3, 2}, f, DType::BF16);
  w.add_i32("d.i32", {4}, i32);
  w.add_i64("e.i64", {2}, i64);
  w.add_u8("f.u8", {1, 3}, u8);
  w.add_f32("g.empty", {0, 4}, {});
  w.set_metadata("format", "pt");
  const auto path = dir / "m.safetensors";
  w.write(path);

  SafetensorsFile file(path);
  EXPECT_EQ(file.metadata().at("format"), "pt");
  EXPECT_EQ(file.tensors().size(), 7u);
  EXPECT_EQ(file.tensor("a.f32").shape, (std::vector<std::int64_t>{2, 3}));
  EXPECT_EQ(file.read_f32("a.f32"), f);
  // F16 holds these values exactly (65504 is the largest F16).
  EXPECT_EQ(file.tensor("b.f16").dtype, DType::F16);
  const auto h = file.read_f32("b.f16");
  for (std::size_t k = 0; k < f.size(); ++k) EXPECT_NEAR(h[k], f[k], std::fabs(f[k]) * 1e-3) << k;
  const auto bf = file.read_f32("c.bf16");
  for (std::size_t k = 0; k < f.size(); ++k) EXPECT_NEAR(bf[k], f[k], std::fabs(f[k]) * 8e-3) << k;
  EXPECT_EQ(bf[1], -2.5f);
  std::vector<std::int32_t> got32(4);
  std::memcpy(got32.data(), file.tensor("d.i32").data.data(), 16);
  EXPECT_EQ(got32, i32);
  std::vector<std::int64_t> got64(2);
  std::memcpy(got64.data(), file.tensor("e.i64").data.data(), 16);
  EXPECT_EQ(got64, i64);
  EXPECT_EQ(std::to_integer<int>(file.tensor("f.u8").data[2]), 255);
  EXPECT_EQ(file.tensor("g.empty").numel(), 0);
  EXPECT_THROW_WITH(file.read_f32("d.i32"), Error, "'d.i32'");
  EXPECT_THROW_WITH(file.tensor("nope"), Error, "'nope'");
  EXPECT_THROW_WITH(file.expect_shape("a.f32", {3, 2}), Error, "[2, 3]");
}

TEST(Safetensors, DataSectionIsEightByteAligned) {
  TempDir dir;
  SafetensorsWriter w;
  const std::vector<float> f{1.0f};
  w.add_f32("x", {1}, f);
  w.write(dir / "a.safetensors");
  const std::string bytes = test::read_bytes(dir / "a.safetensors");
  std::uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | static_cast<unsigned char>(bytes[i]);
  EXPECT_EQ(n % 8, 0u);
  EXPECT_EQ(bytes.size(), 8 + n + 4);
}

TEST(Safetensors, HalfConversionsMatchKnownBitPatterns) {
  // F16 0x3C00 = 1.0, 0xC000 = -2.0, 0x7BFF = 65504; BF16 0x3F80 = 1.0, 0xC040 = -3.0.
  const unsigned char f16[] = {0x00, 0x3C, 0x00, 0xC0, 0xFF, 0x7B};
  std::vector<float> out(3);
  convert_to_f32(DType::F16, std::as_bytes(std::span(f16)), out);
  EXPECT_EQ(out, (std::vector<float>{1.0f, -2.0f, 65504.0f}));
  const unsigned char bf16[] = {0x80, 0x3F, 0x40, 0xC0};
  std::vector<float> out2(2);
  convert_to_f32(DType::BF16, std::as_bytes(std::span(bf16)), out2);
  EXPECT_EQ(out2, (std::vector<float>{1.0f, -3.0f}));
}

TEST(Safetensors, WriterRejectsWrongByteCountAndDuplicates) {
  SafetensorsWriter w;
  const std::vector<float> f{1.0f, 2.0f};
  EXPECT_THROW_WITH(w.add_f32("x", {3}, f), Error, "'x'");
  w.add_f32("x", {2}, f);
  EXPECT_THROW_WITH(w.add_f32("x", {2}, f), Error, "duplicate");
}

struct BadCase {
  const char* name;
  std::string bytes;
  const char* needle;
};

TEST(Safetensors, InvalidFilesGiveClearErrors) {
  TempDir dir;
  const std::string good_header = R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})";
  const std::string data(8, '\0');
  const std::vector<BadCase> cases = {
      {"empty", "", "truncated"},
      {"short_length", std::string(5, '\0'), "truncated"},
      {"huge_header", std::string("\xff\xff\xff\xff\xff\xff\xff\x7f", 8) + "{}", "exceeds"},
      {"header_past_end", header_file(good_header, data).substr(0, 30), "does not fit"},
      {"not_json", header_file("{nope", ""), "not valid JSON"},
      {"not_object", header_file("[1, 2]     ", ""), "does not start with '{'"},
      {"unknown_dtype", header_file(R"({"w":{"dtype":"F64","shape":[1],"data_offsets":[0,8]}})", data), "unsupported dtype F64"},
      {"missing_shape", header_file(R"({"w":{"dtype":"F32","data_offsets":[0,8]}})", data), "missing shape"},
      {"bad_offsets", header_file(R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[8,0]}})", data), "begin 8 > end 0"},
      {"offset_past_end", header_file(R"({"w":{"dtype":"F32","shape":[4],"data_offsets":[0,16]}})", data), "beyond the data section"},
      {"size_mismatch", header_file(R"({"w":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", data), "needs 12"},
      {"negative_dim", header_file(R"({"w":{"dtype":"F32","shape":[-2],"data_offsets":[0,8]}})", data), "non-negative"},
      {"overlap", header_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})", data), "overlap"},
      {"bad_metadata", header_file(R"({"__metadata__":{"k":1},"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})", data), "__metadata__"},
  };
  for (const auto& c : cases) {
    const auto path = dir / (std::string(c.name) + ".safetensors");
    test::write_bytes(path, c.bytes);
    SCOPED_TRACE(c.name);
    EXPECT_THROW_WITH(SafetensorsFile{path}, Error, c.needle);
    EXPECT_THROW_WITH(SafetensorsFile{path}, Error, path.string());
  }
  test::write_bytes(dir / "ok.safetensors", header_file(good_header, data));
  EXPECT_NO_THROW(SafetensorsFile{dir / "ok.safetensors"});
  EXPECT_THROW_WITH(SafetensorsFile{dir / "missing.safetensors"}, Error, "cannot open");
}

TEST(Safetensors, TruncatingAValidFileAnywhereIsAnError) {
  TempDir dir;
  SafetensorsWriter w;
  std::vector<float> f(64, 0.5f);
  w.add_f32("weight", {8, 8}, f);
  w.write(dir / "full.safetensors");
  const std::string bytes = test::read_bytes(dir / "full.safetensors");
  for (std::size_t cut = 0; cut < bytes.size(); cut += 7) {
    test::write_bytes(dir / "cut.safetensors", bytes.substr(0, cut));
    EXPECT_THROW(SafetensorsFile{dir / "cut.safetensors"}, Error) << "cut at " << cut;
  }
}

TEST(Safetensors, FailedWriteLeavesThePreviousFileIntact) {
  TempDir dir;
  SafetensorsWriter w;
  std::vector<float> f{1.0f, 2.0f};
  w.add_f32("x", {2}, f);
  w.write(dir / "m.safetensors");
  const std::string before = test::read_bytes(dir / "m.safetensors");
  // Writing into a folder that does not exist fails before the target is touched.
  EXPECT_THROW(w.write(dir / "no" / "such" / "m.safetensors"), Error);
  EXPECT_EQ(test::read_bytes(dir / "m.safetensors"), before);
  for (const auto& e : std::filesystem::directory_iterator(dir.path()))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << "stray " << e.path();
}

// An independent implementation (Python: struct + json + numpy/torch) reads what we write and
// writes what we read.
TEST(Safetensors, InteroperatesWithAnIndependentPythonImplementation) {
  TempDir dir;
  SafetensorsWriter w;
  const std::vector<float> f{0.5f, -1.25f, 3.0f, 1024.0f};
  w.add_f32("t.f32", {2, 2}, f);
  w.add_f32("t.f16", {4}, f, DType::F16);
  w.add_f32("t.bf16", {4}, f, DType::BF16);
  const std::vector<std::int64_t> i64{5, -6};
  w.add_i64("t.i64", {2}, i64);
  w.set_metadata("who", "uniwm");
  w.write(dir / "ours.safetensors");
  const std::string script = std::string(UNIWM_SOURCE_DIR) + "/tests/worldmodel/safetensors_reference.py";
  const auto r = test::run_command(std::string(UNIWM_PYTHON) + " " + script + " " + (dir / "ours.safetensors").string() + " " +
                                   (dir / "theirs.safetensors").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  SafetensorsFile theirs(dir / "theirs.safetensors");
  EXPECT_EQ(theirs.metadata().at("writer"), "python");
  EXPECT_EQ(theirs.read_f32("x.f32"), (std::vector<float>{1.5f, -2.0f, 0.25f}));
  EXPECT_EQ(theirs.read_f32("x.f16"), (std::vector<float>{1.5f, -2.0f, 0.25f}));
  EXPECT_EQ(theirs.read_f32("x.bf16"), (std::vector<float>{1.5f, -2.0f, 0.25f}));
  EXPECT_EQ(theirs.tensor("x.u8").shape, (std::vector<std::int64_t>{2, 2}));
}

}  // namespace
}  // namespace uniwm::worldmodel
