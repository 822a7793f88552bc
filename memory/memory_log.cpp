#include "memory/memory_log.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <vector>

#include "worldmodel/error.h"

namespace uniwm::memory {

static_assert(std::endian::native == std::endian::little, "the memory log is written little endian");

namespace {

constexpr std::uint32_t kMagic = 0x524D5755;  // "UWMR"
constexpr std::uint32_t kEntry = 1, kReset = 2;
constexpr std::size_t kHeader = 4 + 4 + 8 + 8 + 4 + 4;
constexpr std::uint32_t kMaxPayload = 1u << 30;

template <class T>
void put(std::string& s, T v) {
  s.append(reinterpret_cast<const char*>(&v), sizeof v);
}

template <class T>
T get(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

std::uint32_t crc(const char* data, std::size_t n) {
  return static_cast<std::uint32_t>(crc32(0L, reinterpret_cast<const Bytef*>(data), static_cast<uInt>(n)));
}

std::string encode(const IntraStepMemory& e) {
  std::string s;
  put<std::uint32_t>(s, static_cast<std::uint32_t>(e.layers.size()));
  for (const auto& l : e.layers) {
    put<std::int32_t>(s, l.layer);
    put<std::int32_t>(s, static_cast<std::int32_t>(l.k.rows()));
    put<std::int32_t>(s, static_cast<std::int32_t>(l.k.cols()));
    s.append(reinterpret_cast<const char*>(l.k.data()), sizeof(float) * l.k.size());
    s.append(reinterpret_cast<const char*>(l.v.data()), sizeof(float) * l.v.size());
  }
  return s;
}

IntraStepMemory decode(const char* p, std::size_t n, int step, const std::string& where) {
  IntraStepMemory e;
  e.step = step;
  std::size_t at = 0;
  auto need = [&](std::size_t k) {
    if (n - at < k) throw Error(where + ": entry payload ends early");
  };
  need(4);
  const auto layers = get<std::uint32_t>(p + at);
  at += 4;
  for (std::uint32_t i = 0; i < layers; ++i) {
    need(12);
    LayerKv l;
    l.layer = get<std::int32_t>(p + at);
    const auto rows = get<std::int32_t>(p + at + 4), cols = get<std::int32_t>(p + at + 8);
    at += 12;
    if (rows < 0 || cols < 0) throw Error(where + ": negative shape");
    const std::size_t bytes = sizeof(float) * static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
    need(2 * bytes);
    l.k.resize(rows, cols);
    l.v.resize(rows, cols);
    std::memcpy(l.k.data(), p + at, bytes);
    std::memcpy(l.v.data(), p + at + bytes, bytes);
    at += 2 * bytes;
    e.layers.push_back(std::move(l));
  }
  if (at != n) throw Error(where + ": entry payload has trailing bytes");
  return e;
}

void write_all(int fd, const char* data, std::size_t n, const std::string& where) {
  while (n > 0) {
    const ssize_t w = ::write(fd, data, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      throw Error(where + ": write failed: " + std::strerror(errno));
    }
    data += w;
    n -= static_cast<std::size_t>(w);
  }
}

}  // namespace

MemoryLog::MemoryLog(std::filesystem::path path, LogAccess access) : path_(std::move(path)), access_(access) {
  if (access_ == LogAccess::ReadWrite && path_.has_parent_path()) std::filesystem::create_directories(path_.parent_path());
  fd_ = access_ == LogAccess::ReadOnly ? ::open(path_.c_str(), O_RDONLY | O_CLOEXEC) : ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw Error(path_.string() + ": cannot open memory log: " + std::strerror(errno));
  try {
    replay();
  } catch (...) {
    ::close(fd_);
    throw;
  }
}

MemoryLog::~MemoryLog() {
  if (fd_ >= 0) ::close(fd_);
}

namespace {

// The length of the record at `at` if it is whole and intact (magic, plausible size, checksum), else 0.
std::uint64_t intact_record(const char* buf, std::uint64_t size, std::uint64_t at) {
  if (size - at < kHeader + 4) return 0;
  const char* p = buf + at;
  if (get<std::uint32_t>(p) != kMagic) return 0;
  const std::uint32_t payload = get<std::uint32_t>(p + 28);
  if (payload > kMaxPayload || size - at < kHeader + payload + 4) return 0;
  return crc(p, kHeader + payload) == get<std::uint32_t>(p + kHeader + payload) ? kHeader + payload + 4 : 0;
}

// Why the bytes at `at` are not an intact record.
std::string what_is_wrong(const char* buf, std::uint64_t size, std::uint64_t at) {
  const char* p = buf + at;
  if (size - at < kHeader) return "too short for a record header";
  if (get<std::uint32_t>(p) != kMagic) return "bad magic";
  const std::uint32_t payload = get<std::uint32_t>(p + 28);
  if (payload > kMaxPayload) return "payload size " + std::to_string(payload) + " is implausible";
  if (size - at < kHeader + payload + 4) return "the record runs past the end of the file";
  return "checksum mismatch";
}

// The offset of the first intact record at or after `from`, or `size` if there is none.
std::uint64_t next_intact(const char* buf, std::uint64_t size, std::uint64_t from) {
  const char first = static_cast<char>(kMagic & 0xFF);
  for (std::uint64_t at = from; at + kHeader + 4 <= size; ++at) {
    const void* hit = std::memchr(buf + at, first, size - at);
    if (!hit) break;
    at = static_cast<std::uint64_t>(static_cast<const char*>(hit) - buf);
    if (intact_record(buf, size, at)) return at;
  }
  return size;
}

// Whether the bytes at `at` begin as a record does (what a write cut short leaves).
bool starts_a_record(const char* buf, std::uint64_t size, std::uint64_t at) {
  const std::uint32_t magic = kMagic;
  return std::memcmp(buf + at, &magic, std::min<std::uint64_t>(4, size - at)) == 0;
}

}  // namespace

void MemoryLog::replay() {
  struct stat st {};
  if (::fstat(fd_, &st) != 0) throw Error(path_.string() + ": fstat failed");
  const auto size = static_cast<std::uint64_t>(st.st_size);
  std::vector<char> buf(size);
  if (size > 0 && ::pread(fd_, buf.data(), size, 0) != static_cast<ssize_t>(size))
    throw Error(path_.string() + ": cannot read the memory log");
  const char* b = buf.data();
  std::uint64_t at = 0;
  while (at < size) {
    const std::string where = path_.string() + ": record at offset " + std::to_string(at);
    const std::uint64_t length = intact_record(b, size, at);
    if (length == 0) {
      const std::uint64_t next = next_intact(b, size, at + 1);
      if (next < size) {
        // Damage with intact records after it: skip and report the damaged bytes, keep them in
        // the file as they are, and go on with the records that follow.
        recovery_.damaged.push_back({at, next - at, where + ": " + what_is_wrong(b, size, at) + "; " + std::to_string(next - at) +
                                                        " bytes skipped up to the next intact record at offset " + std::to_string(next)});
        at = next;
        continue;
      }
      if (starts_a_record(b, size, at)) {
        // A final record that began but never completed (a crash mid-append): it was never
        // acknowledged, so it is cut off and appending continues after the last intact record.
        recovery_.torn_bytes = size - at;
        if (access_ == LogAccess::ReadWrite && (::ftruncate(fd_, static_cast<off_t>(at)) != 0 || ::fdatasync(fd_) != 0))
          throw Error(where + ": cannot cut off the torn final record");
        break;
      }
      if (at == 0) throw Error(where + ": bad magic and no intact record anywhere (not a UniWM memory log); the file was left as it is");
      recovery_.damaged.push_back({at, size - at, where + ": " + what_is_wrong(b, size, at) + "; the last " + std::to_string(size - at) +
                                                      " bytes are not a record and were left as they are"});
      break;
    }
    const char* p = b + at;
    const auto kind = get<std::uint32_t>(p + 4);
    const auto episode = get<std::uint64_t>(p + 8);
    const auto request = get<std::uint64_t>(p + 16);
    const auto step = get<std::int32_t>(p + 24);
    const std::uint32_t payload = get<std::uint32_t>(p + 28);
    try {
      if (kind == kEntry) {
        apply_entry(episode, p + kHeader, payload, step, where);
      } else if (kind == kReset) {
        banks_[episode].reset();
        ++recovery_.resets;
      } else {
        throw Error(where + ": unknown record kind " + std::to_string(kind));
      }
      if (request) applied_.insert(request);
    } catch (const Error& e) {
      recovery_.skipped.push_back({at, e.what()});
    }
    at += length;
  }
  if (::lseek(fd_, 0, SEEK_END) < 0) throw Error(path_.string() + ": seek failed");
}

void MemoryLog::apply_entry(std::uint64_t episode, const char* payload, std::size_t bytes, int step, const std::string& where) {
  IntraStepMemory entry = decode(payload, bytes, step, where);
  auto it = banks_.find(episode);
  try {
    validate(entry, it == banks_.end() ? nullptr : &it->second);
  } catch (const Error& e) {
    throw Error(where + " (episode " + std::to_string(episode) + "): " + e.what() + "; skipped");
  }
  banks_[episode].append(std::move(entry));
  ++recovery_.entries;
}

std::map<std::uint64_t, std::vector<int>> MemoryLog::steps_by_episode() const {
  std::map<std::uint64_t, std::vector<int>> steps;
  for (const auto& [episode, bank] : banks_)
    for (const auto& e : bank.entries()) steps[episode].push_back(e.step);
  return steps;
}

std::string LogRecovery::summary(const std::string& log_name) const {
  std::string s = log_name + ": recovered " + std::to_string(entries) + " entries, " + std::to_string(resets) + " resets";
  if (torn_bytes) s += ", cut off a torn final record of " + std::to_string(torn_bytes) + " bytes";
  if (!damaged.empty()) {
    s += ", skipped " + std::to_string(damaged.size()) + " damaged byte range(s) (kept in the file):";
    for (const auto& d : damaged) s += " [" + d.reason + "]";
  }
  if (!skipped.empty()) {
    s += ", skipped " + std::to_string(skipped.size()) + " record(s) that cannot be applied (kept in the file):";
    for (const auto& r : skipped) s += " [" + r.reason + "]";
  }
  return s;
}

void MemoryLog::validate(const IntraStepMemory& e, const CrossStepBank* earlier) {
  if (earlier) earlier->check_next(e);
  if (e.layers.empty()) throw Error("memory entry for step " + std::to_string(e.step) + " has no layers");
  const IntraStepMemory* first = earlier && earlier->size() ? &earlier->entries().front() : nullptr;
  if (first && first->layers.size() != e.layers.size())
    throw Error("memory entry for step " + std::to_string(e.step) + " has " + std::to_string(e.layers.size()) +
                " layers, the episode's earlier entries " + std::to_string(first->layers.size()));
  for (std::size_t i = 0; i < e.layers.size(); ++i) {
    const LayerKv& l = e.layers[i];
    const std::string name = "memory entry step " + std::to_string(e.step) + " layer " + std::to_string(l.layer);
    if (l.k.rows() != l.v.rows() || l.k.cols() != l.v.cols()) throw Error(name + ": K and V shapes differ");
    if (l.k.size() == 0) throw Error(name + ": empty K/V");
    if (!l.k.allFinite()) throw Error(name + ": K holds NaN or Inf");
    if (!l.v.allFinite()) throw Error(name + ": V holds NaN or Inf");
    if (first && (first->layers[i].layer != l.layer || first->layers[i].k.cols() != l.k.cols()))
      throw Error(name + ": layer or width differs from the episode's earlier entries");
  }
}

void MemoryLog::write_record(std::uint32_t kind, std::uint64_t episode, std::uint64_t request_id, std::int32_t step,
                             const std::string& payload) {
  if (access_ == LogAccess::ReadOnly) throw Error(path_.string() + ": the memory log was opened read-only");
  if (payload.size() > kMaxPayload) throw Error(path_.string() + ": memory entry of " + std::to_string(payload.size()) + " bytes is too large");
  std::string r;
  r.reserve(kHeader + payload.size() + 4);
  put<std::uint32_t>(r, kMagic);
  put<std::uint32_t>(r, kind);
  put<std::uint64_t>(r, episode);
  put<std::uint64_t>(r, request_id);
  put<std::int32_t>(r, step);
  put<std::uint32_t>(r, static_cast<std::uint32_t>(payload.size()));
  r += payload;
  put<std::uint32_t>(r, crc(r.data(), r.size()));
  const off_t before = ::lseek(fd_, 0, SEEK_END);
  try {
    write_all(fd_, r.data(), r.size(), path_.string());
    if (::fdatasync(fd_) != 0) throw Error(path_.string() + ": fdatasync failed: " + std::strerror(errno));
  } catch (...) {
    // Leave no partial record behind for the next append to follow.
    if (before >= 0 && ::ftruncate(fd_, before) == 0) ::lseek(fd_, 0, SEEK_END);
    throw;
  }
}

void MemoryLog::append(std::uint64_t episode, const IntraStepMemory& entry, std::uint64_t request_id) {
  if (applied(request_id)) return;
  auto it = banks_.find(episode);
  validate(entry, it == banks_.end() ? nullptr : &it->second);
  write_record(kEntry, episode, request_id, entry.step, encode(entry));
  banks_[episode].append(entry);
  if (request_id) applied_.insert(request_id);
}

void MemoryLog::reset(std::uint64_t episode, std::uint64_t request_id) {
  if (applied(request_id)) return;
  write_record(kReset, episode, request_id, 0, {});
  banks_[episode].reset();
  if (request_id) applied_.insert(request_id);
}

const CrossStepBank& MemoryLog::bank(std::uint64_t episode) const {
  static const CrossStepBank empty;
  auto it = banks_.find(episode);
  return it == banks_.end() ? empty : it->second;
}

}  // namespace uniwm::memory
