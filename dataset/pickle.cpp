#include "dataset/pickle.h"

#include <bit>
#include <cstring>
#include <map>

#include "worldmodel/error.h"

namespace uniwm::dataset {

using Kind = PyValue::Kind;

std::string kind_name(Kind kind) {
  switch (kind) {
    case Kind::None: return "None";
    case Kind::Bool: return "bool";
    case Kind::Int: return "int";
    case Kind::Float: return "float";
    case Kind::Str: return "str";
    case Kind::Bytes: return "bytes";
    case Kind::List: return "list";
    case Kind::Tuple: return "tuple";
    case Kind::Dict: return "dict";
    case Kind::Global: return "global";
    case Kind::Array: return "ndarray";
    case Kind::Dtype: return "dtype";
    case Kind::Empty: return "object";
  }
  return "?";
}

const PyValue* PyValue::get(const std::string& key) const {
  for (const auto& [k, v] : entries)
    if ((k->kind == Kind::Str || k->kind == Kind::Bytes) && k->text == key) return v;
  return nullptr;
}

namespace {

constexpr std::size_t kMaxElements = std::size_t{1} << 28;

class Unpickler {
 public:
  Unpickler(std::span<const std::uint8_t> data, const std::string& where, Pickle& out)
      : data_(data), where_(where), out_(out) {}

  PyPtr run() {
    while (true) {
      if (pos_ >= data_.size()) fail("pickle ends without STOP (truncated?)");
      op_offset_ = pos_;
      op_ = data_[pos_++];
      if (op_ == '.') break;
      step();
    }
    if (stack_.size() != 1) fail("STOP with " + std::to_string(stack_.size()) + " values on the stack");
    return stack_.back();
  }

 private:
  PyPtr make(Kind k) {
    out_.values.push_back(std::make_unique<PyValue>());
    out_.values.back()->kind = k;
    return out_.values.back().get();
  }

  [[noreturn]] void fail(const std::string& what) const {
    char op[8];
    std::snprintf(op, sizeof op, "0x%02x", op_);
    throw Error(where_ + ": pickle opcode " + op + " at offset " + std::to_string(op_offset_) + ": " + what);
  }

  std::span<const std::uint8_t> take(std::uint64_t n) {
    if (n > data_.size() - pos_) fail("needs " + std::to_string(n) + " bytes, " + std::to_string(data_.size() - pos_) + " left (truncated?)");
    auto s = data_.subspan(pos_, n);
    pos_ += n;
    return s;
  }
  std::uint64_t le(int bytes) {
    auto s = take(bytes);
    std::uint64_t v = 0;
    for (int i = bytes - 1; i >= 0; --i) v = (v << 8) | s[i];
    return v;
  }
  std::string text(std::uint64_t n) {
    auto s = take(n);
    return std::string(reinterpret_cast<const char*>(s.data()), s.size());
  }
  std::string line() {
    std::size_t end = pos_;
    while (end < data_.size() && data_[end] != '\n') ++end;
    if (end >= data_.size()) fail("unterminated text line");
    std::string s(reinterpret_cast<const char*>(data_.data() + pos_), end - pos_);
    pos_ = end + 1;
    return s;
  }

  PyPtr pop() {
    if (stack_.empty() || (!marks_.empty() && stack_.size() <= marks_.back())) fail("stack underflow");
    auto v = stack_.back();
    stack_.pop_back();
    return v;
  }
  PyPtr& top() {
    if (stack_.empty()) fail("stack underflow");
    return stack_.back();
  }
  std::vector<PyPtr> pop_mark() {
    if (marks_.empty()) fail("no MARK");
    const std::size_t m = marks_.back();
    marks_.pop_back();
    std::vector<PyPtr> items(stack_.begin() + static_cast<std::ptrdiff_t>(m), stack_.end());
    stack_.resize(m);
    return items;
  }
  void push(PyPtr v) { stack_.push_back(std::move(v)); }
  void push_text(Kind k, std::uint64_t n) {
    auto v = make(k);
    v->text = text(n);
    push(v);
  }
  PyPtr& container(Kind k) {
    PyPtr& t = top();
    if (t->kind != k) fail("expected a " + kind_name(k) + " on the stack, found " + kind_name(t->kind));
    return t;
  }

  void step() {
    switch (op_) {
      case 0x80: take(1); break;               // PROTO
      case 0x95: take(8); break;               // FRAME: a hint, the data follows inline
      case '}': push(make(Kind::Dict)); break;
      case ']': push(make(Kind::List)); break;
      case ')': push(make(Kind::Tuple)); break;
      case '(': marks_.push_back(stack_.size()); break;
      case 'N': push(make(Kind::None)); break;
      case 0x88:
      case 0x89: {
        auto v = make(Kind::Bool);
        v->boolean = op_ == 0x88;
        push(v);
        break;
      }
      case 'J': push_int(static_cast<std::int32_t>(le(4))); break;
      case 'K': push_int(static_cast<std::int64_t>(le(1))); break;
      case 'M': push_int(static_cast<std::int64_t>(le(2))); break;
      case 0x8a: {  // LONG1
        const auto n = le(1);
        if (n > 8) fail("integer of " + std::to_string(n) + " bytes is too large");
        auto s = take(n);
        std::uint64_t u = 0;
        for (std::size_t i = n; i-- > 0;) u = (u << 8) | s[i];
        std::int64_t v = static_cast<std::int64_t>(u);
        if (n > 0 && n < 8 && (s[n - 1] & 0x80)) v -= static_cast<std::int64_t>(std::uint64_t{1} << (8 * n));
        push_int(v);
        break;
      }
      case 'G': {
        const std::uint64_t bits = __builtin_bswap64(le(8));  // big-endian on the wire
        auto v = make(Kind::Float);
        v->number = std::bit_cast<double>(bits);
        push(v);
        break;
      }
      case 'X': push_text(Kind::Str, le(4)); break;
      case 0x8c: push_text(Kind::Str, le(1)); break;
      case 0x8d: push_text(Kind::Str, le(8)); break;
      case 'T': push_text(Kind::Bytes, le(4)); break;   // BINSTRING (Python 2 str)
      case 'U': push_text(Kind::Bytes, le(1)); break;   // SHORT_BINSTRING
      case 'C': push_text(Kind::Bytes, le(1)); break;
      case 'B': push_text(Kind::Bytes, le(4)); break;
      case 0x8e: push_text(Kind::Bytes, le(8)); break;
      case 0x96: push_text(Kind::Bytes, le(8)); break;  // BYTEARRAY8
      case 0x98: break;                                 // READONLY_BUFFER: no effect in-band
      case 0x97: fail("out-of-band buffers (NEXT_BUFFER) are not supported");
      case 'q': memo_[static_cast<std::uint32_t>(le(1))] = top(); break;
      case 'r': memo_[static_cast<std::uint32_t>(le(4))] = top(); break;
      case 0x94: memo_[static_cast<std::uint32_t>(memo_.size())] = top(); break;
      case 'h':
      case 'j': {
        const auto key = static_cast<std::uint32_t>(le(op_ == 'h' ? 1 : 4));
        auto it = memo_.find(key);
        if (it == memo_.end()) fail("memo key " + std::to_string(key) + " not defined");
        push(it->second);
        break;
      }
      case 's': {
        auto value = pop();
        auto key = pop();
        container(Kind::Dict)->entries.emplace_back(key, value);
        break;
      }
      case 'u': {
        auto items = pop_mark();
        if (items.size() % 2) fail("SETITEMS with an odd number of items");
        auto& d = container(Kind::Dict);
        for (std::size_t i = 0; i < items.size(); i += 2) d->entries.emplace_back(items[i], items[i + 1]);
        break;
      }
      case 'a': {
        auto v = pop();
        container(Kind::List)->items.push_back(v);
        break;
      }
      case 'e': {
        auto items = pop_mark();
        auto& l = container(Kind::List);
        l->items.insert(l->items.end(), items.begin(), items.end());
        break;
      }
      case 't': {
        auto t = make(Kind::Tuple);
        t->items = pop_mark();
        push(t);
        break;
      }
      case 0x85:
      case 0x86:
      case 0x87: {
        const int n = op_ - 0x84;
        auto t = make(Kind::Tuple);
        t->items.resize(n);
        for (int i = n - 1; i >= 0; --i) t->items[i] = pop();
        push(t);
        break;
      }
      case 'c': {
        const std::string module = line();
        const std::string name = line();
        push_global(module, name);
        break;
      }
      case 0x93: {
        auto name = pop();
        auto module = pop();
        if (name->kind != Kind::Str || module->kind != Kind::Str) fail("STACK_GLOBAL needs two strings");
        push_global(module->text, name->text);
        break;
      }
      case 'R': {
        auto args = pop();
        auto callable = pop();
        push(reduce(callable, args));
        break;
      }
      case 'b': {
        auto state = pop();
        build(top(), state);
        break;
      }
      default:
        fail("not supported (only the binary opcodes of protocols 2-5 that numpy pickles use are)");
    }
  }

  void push_int(std::int64_t v) {
    auto p = make(Kind::Int);
    p->integer = v;
    push(p);
  }

  void push_global(const std::string& module, const std::string& name) {
    static const char* const allowed[] = {
        "numpy.core.multiarray._reconstruct", "numpy._core.multiarray._reconstruct", "numpy.ndarray", "numpy.dtype",
        "numpy.core.multiarray.scalar",       "numpy._core.multiarray.scalar",       "_codecs.encode",
        "numpy.core.numeric._frombuffer",     "numpy._core.numeric._frombuffer"};
    const std::string full = module + "." + name;
    for (const char* a : allowed)
      if (full == a) {
        auto g = make(Kind::Global);
        g->text = full;
        push(g);
        return;
      }
    fail("global '" + full + "' is not allowed (this reader never executes code)");
  }

  static bool ends_with(const std::string& s, const char* suffix) {
    const std::size_t n = std::strlen(suffix);
    return s.size() >= n && s.compare(s.size() - n, n, suffix) == 0;
  }

  std::vector<std::int64_t> shape_of(const PyValue& t) {
    if (t.kind != Kind::Tuple) fail("array shape is a " + kind_name(t.kind) + ", expected a tuple");
    std::vector<std::int64_t> shape;
    std::size_t n = 1;
    for (const auto& d : t.items) {
      if (d->kind != Kind::Int || d->integer < 0) fail("array shape entries must be non-negative integers");
      shape.push_back(d->integer);
      if (d->integer != 0 && n > kMaxElements / static_cast<std::size_t>(d->integer)) fail("array too large");
      n *= static_cast<std::size_t>(d->integer);
    }
    return shape;
  }

  PyPtr reduce(const PyPtr& callable, const PyPtr& args) {
    if (callable->kind != Kind::Global) fail("REDUCE on a " + kind_name(callable->kind));
    if (args->kind != Kind::Tuple) fail("REDUCE arguments are not a tuple");
    const std::string& f = callable->text;
    const auto& a = args->items;
    if (ends_with(f, "multiarray._reconstruct")) {
      PyPtr v = make(Kind::Array);  // filled by BUILD
      v->array.dtype = "";
      return v;
    }
    if (f == "numpy.dtype") {
      if (a.empty() || a[0]->kind != Kind::Str) fail("numpy.dtype needs a type string");
      auto v = make(Kind::Dtype);
      v->text = "=" + a[0]->text;  // byte order set by BUILD
      return v;
    }
    if (f == "_codecs.encode") {
      // Protocol 2 stores bytes as _codecs.encode(latin-1 text, 'latin1').
      if (a.size() != 2 || a[0]->kind != Kind::Str || a[1]->kind != Kind::Str) fail("_codecs.encode needs (str, encoding)");
      if (a[1]->text != "latin1" && a[1]->text != "latin-1") fail("_codecs.encode with encoding '" + a[1]->text + "'");
      auto v = make(Kind::Bytes);
      const std::string& s = a[0]->text;
      for (std::size_t i = 0; i < s.size(); ++i) {
        const auto c = static_cast<unsigned char>(s[i]);
        if (c < 0x80) {
          v->text.push_back(static_cast<char>(c));
        } else if ((c == 0xC2 || c == 0xC3) && i + 1 < s.size()) {
          v->text.push_back(static_cast<char>(((c & 0x03) << 6) | (static_cast<unsigned char>(s[i + 1]) & 0x3F)));
          ++i;
        } else {
          fail("_codecs.encode: text is not latin-1");
        }
      }
      return v;
    }
    if (ends_with(f, "multiarray.scalar")) {
      if (a.size() != 2 || a[0]->kind != Kind::Dtype || a[1]->kind != Kind::Bytes) fail("numpy scalar needs (dtype, bytes)");
      NdArray tmp;
      decode_numeric(a[0]->text, a[1]->text, 1, false, tmp);
      auto v = make(Kind::Float);
      v->number = tmp.values[0];
      return v;
    }
    if (ends_with(f, "numeric._frombuffer")) {
      if (a.size() != 4 || a[0]->kind != Kind::Bytes || a[1]->kind != Kind::Dtype || a[3]->kind != Kind::Str)
        fail("_frombuffer needs (buffer, dtype, shape, order)");
      auto v = make(Kind::Array);
      v->array.shape = shape_of(*a[2]);
      v->array.dtype = a[1]->text;
      decode_numeric(a[1]->text, a[0]->text, numel(v->array.shape), a[3]->text == "F", v->array);
      return v;
    }
    fail("REDUCE of '" + f + "' is not supported");
  }

  static std::size_t numel(const std::vector<std::int64_t>& shape) {
    std::size_t n = 1;
    for (auto d : shape) n *= static_cast<std::size_t>(d);
    return n;
  }

  // Raw bytes of `count` elements of `dtype` ("<f8", ">i8", "|u1", ...) into doubles in C order.
  void decode_numeric(const std::string& dtype, const std::string& raw, std::size_t count, bool fortran, NdArray& out) {
    if (dtype.size() < 3) fail("dtype '" + dtype + "' not understood");
    const char order = dtype[0], kind = dtype[1];
    int size = 0;
    try {
      size = std::stoi(dtype.substr(2));
    } catch (const std::exception&) {
      fail("dtype '" + dtype + "' not understood");
    }
    const bool big = order == '>';
    const bool ok = (kind == 'f' && (size == 4 || size == 8)) || (kind == 'i' && (size == 1 || size == 2 || size == 4 || size == 8)) ||
                    (kind == 'u' && (size == 1 || size == 2 || size == 4 || size == 8)) || (kind == 'b' && size == 1);
    if (!ok) fail("dtype '" + dtype + "' is not supported (float32/64, integers, bool)");
    if (raw.size() != count * static_cast<std::size_t>(size))
      fail("array data holds " + std::to_string(raw.size()) + " bytes, " + std::to_string(count) + " elements of " + dtype +
           " need " + std::to_string(count * size));
    std::vector<double> values(count);
    for (std::size_t i = 0; i < count; ++i) {
      std::uint64_t u = 0;
      for (int b = 0; b < size; ++b) {
        const auto byte = static_cast<std::uint8_t>(raw[i * size + (big ? b : size - 1 - b)]);
        u = (u << 8) | byte;
      }
      double v;
      if (kind == 'f') v = size == 8 ? std::bit_cast<double>(u) : std::bit_cast<float>(static_cast<std::uint32_t>(u));
      else if (kind == 'i') v = static_cast<double>(static_cast<std::int64_t>(u << (64 - 8 * size)) >> (64 - 8 * size));
      else v = static_cast<double>(u);
      values[i] = v;
    }
    if (fortran && out.shape.size() > 1) values = fortran_to_c(values, out.shape);
    out.values = std::move(values);
  }

  template <typename T>
  static std::vector<T> fortran_to_c(const std::vector<T>& f, const std::vector<std::int64_t>& shape) {
    std::vector<T> c(f.size());
    const std::size_t nd = shape.size();
    std::vector<std::int64_t> idx(nd, 0);
    for (std::size_t lin = 0; lin < f.size(); ++lin) {
      // lin walks C order; compute the Fortran offset of the same index.
      std::size_t off = 0, stride = 1;
      for (std::size_t d = 0; d < nd; ++d) {
        off += static_cast<std::size_t>(idx[d]) * stride;
        stride *= static_cast<std::size_t>(shape[d]);
      }
      c[lin] = f[off];
      for (std::size_t d = nd; d-- > 0;) {
        if (++idx[d] < shape[d]) break;
        idx[d] = 0;
      }
    }
    return c;
  }

  void build(PyPtr& obj, const PyPtr& state) {
    if (obj->kind == Kind::Dtype) {
      if (state->kind != Kind::Tuple || state->items.size() < 2 || state->items[1]->kind != Kind::Str)
        fail("dtype state not understood");
      const std::string& order = state->items[1]->text;
      obj->text[0] = order == ">" ? '>' : (order == "|" ? '|' : '<');
      return;
    }
    if (obj->kind != Kind::Array) fail("BUILD on a " + kind_name(obj->kind) + " is not supported");
    if (state->kind != Kind::Tuple || state->items.size() != 5) fail("ndarray state is not a 5-tuple");
    const auto& s = state->items;
    if (s[2]->kind != Kind::Dtype) fail("ndarray state has no dtype");
    if (s[3]->kind != Kind::Bool) fail("ndarray state: is_fortran is not a bool");
    NdArray& arr = obj->array;
    arr.shape = shape_of(*s[1]);
    arr.dtype = s[2]->text;
    const std::size_t n = numel(arr.shape);
    const bool fortran = s[3]->boolean;
    if (arr.dtype.size() >= 2 && arr.dtype[1] == 'O') {
      if (s[4]->kind != Kind::List) fail("object array data is not a list");
      if (s[4]->items.size() != n)
        fail("object array holds " + std::to_string(s[4]->items.size()) + " items, shape needs " + std::to_string(n));
      arr.objects = fortran && arr.shape.size() > 1 ? fortran_to_c(s[4]->items, arr.shape) : s[4]->items;
      return;
    }
    if (s[4]->kind != Kind::Bytes) fail("ndarray data is a " + kind_name(s[4]->kind) + ", expected bytes");
    decode_numeric(arr.dtype, s[4]->text, n, fortran, arr);
  }

  std::span<const std::uint8_t> data_;
  std::string where_;
  std::size_t pos_ = 0, op_offset_ = 0;
  std::uint8_t op_ = 0;
  std::vector<PyPtr> stack_;
  std::vector<std::size_t> marks_;
  std::map<std::uint32_t, PyPtr> memo_;
  Pickle& out_;
};

}  // namespace

Pickle load_pickle(std::span<const std::uint8_t> data, const std::string& where) {
  Pickle p;
  p.root = Unpickler(data, where, p).run();
  return p;
}

}  // namespace uniwm::dataset
