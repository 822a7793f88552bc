#pragma once
// A small, safe interpreter of the Python pickle opcodes that visualnav-transformer's
// traj_data.pkl files use (protocols 2 to 5), including numpy's reconstruction of arrays
// (numpy 1.x `numpy.core...` and 2.x `numpy._core...` paths). It never executes anything:
// only a fixed list of globals is understood, everything else is an error naming the opcode
// or global and its offset. No Debian package reads pickles from C++, so it is written here.
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace uniwm::dataset {

struct PyValue;
// Values point at each other (a pickle may even build cycles through its memo), so they are
// owned by the Pickle that holds them all, and refer to each other by plain pointers.
using PyPtr = PyValue*;

// A numpy array decoded to doubles in C order (object arrays keep their items).
struct NdArray {
  std::string dtype;  // "<f8", "<f4", "<i8", "|O", ...
  std::vector<std::int64_t> shape;
  std::vector<double> values;
  std::vector<PyPtr> objects;  // object arrays only, C order
  bool is_object() const { return dtype.size() >= 2 && dtype[1] == 'O'; }
};

struct PyValue {
  enum class Kind { None, Bool, Int, Float, Str, Bytes, List, Tuple, Dict, Global, Array, Dtype, Empty };
  Kind kind = Kind::None;
  bool boolean = false;
  std::int64_t integer = 0;
  double number = 0.0;
  std::string text;                               // Str, Bytes, Global ("module.name"), Dtype ("<f8")
  std::vector<PyPtr> items;                       // List, Tuple
  std::vector<std::pair<PyPtr, PyPtr>> entries;   // Dict, in insertion order
  NdArray array;                                  // Array

  // Dict lookup by a str (or bytes) key; nullptr when absent.
  const PyValue* get(const std::string& key) const;
};

std::string kind_name(PyValue::Kind kind);

// A parsed pickle: every value it built, and the one it returned.
struct Pickle {
  std::vector<std::unique_ptr<PyValue>> values;
  PyPtr root = nullptr;
};

// Parses a whole pickle. `where` (a file name) prefixes every error.
Pickle load_pickle(std::span<const std::uint8_t> data, const std::string& where);

}  // namespace uniwm::dataset
