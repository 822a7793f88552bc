#include "dataset/pickle_writer.h"

#include <cstring>

namespace uniwm::dataset {
namespace {

void put_u32(std::string& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

void short_str(std::string& out, const std::string& s) {
  out.push_back('\x8c');
  out.push_back(static_cast<char>(s.size()));
  out += s;
}

void put_int(std::string& out, std::int64_t v) {
  out.push_back('J');
  put_u32(out, static_cast<std::uint32_t>(static_cast<std::int32_t>(v)));
}

}  // namespace

std::string pickle_float64_dict(const std::vector<NamedArray>& arrays) {
  std::string out;
  out += "\x80\x04";  // PROTO 4 (no FRAME: frames are optional)
  out += "}(";        // EMPTY_DICT, MARK
  for (const auto& a : arrays) {
    short_str(out, a.name);
    // numpy.core.multiarray._reconstruct(numpy.ndarray, (0,), b'b')
    short_str(out, "numpy.core.multiarray");
    short_str(out, "_reconstruct");
    out += '\x93';
    short_str(out, "numpy");
    short_str(out, "ndarray");
    out += '\x93';
    out += std::string("K\x00\x85", 3);  // (0,)
    out += std::string("C\x01" "b", 3);
    out += "\x87R";  // TUPLE3, REDUCE
    // state: (1, shape, dtype('f8', False, True) with state (3, '<', None, None, None, -1, -1, 0), False, data)
    out += "(K\x01";
    out += '(';
    for (auto d : a.shape) put_int(out, d);
    out += 't';
    short_str(out, "numpy");
    short_str(out, "dtype");
    out += '\x93';
    short_str(out, "f8");
    out += "\x89\x88\x87R";
    out += "(K\x03";
    short_str(out, "<");
    out += std::string("NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00t", 16);
    out += 'b';       // BUILD dtype
    out += '\x89';    // is_fortran = False
    out += 'B';       // BINBYTES
    put_u32(out, static_cast<std::uint32_t>(a.values.size() * 8));
    const std::size_t at = out.size();
    out.resize(at + a.values.size() * 8);
    std::memcpy(out.data() + at, a.values.data(), a.values.size() * 8);  // little-endian host
    out += "tb";  // state tuple, BUILD
  }
  out += "u.";  // SETITEMS, STOP
  return out;
}

}  // namespace uniwm::dataset
