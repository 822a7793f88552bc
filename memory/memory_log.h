#pragma once
// The memory store's system of record: an append-only file of cross-step memory entries and
// episode resets. Every record carries a CRC-32 and is fdatasync'ed before append() returns, so
// an acknowledged entry survives a kill or power loss. Opening replays the file into per-episode
// banks; a torn final record (a crash mid-append, never acknowledged) is cut off, while damaged
// bytes followed by intact records (a flipped bit, a bad sector) are skipped up to the next
// intact record and reported with their offset, and left in the file: the store still starts
// with every intact record. A file with no intact record and no magic is refused untouched.
// A whole, intact record that cannot be applied (a step out of order, another layer layout:
// written by an older version that validated less) is skipped and reported; every record
// before and after it is kept, so one bad append never stops the store from starting.
//
// Record layout (little endian): u32 magic 'UWMR', u32 kind (1 entry, 2 reset), u64 episode,
// u64 request id (0: none), i32 step, u32 payload bytes, payload, u32 CRC-32 of everything
// before it in the record. Request ids make a re-issued append idempotent across restarts.
// Entry payload: u32 layer count, then per layer i32 layer, i32 rows, i32 cols, rows*cols f32
// keys, rows*cols f32 values.
#include <cstdint>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "memory/hierarchical_memory.h"

namespace uniwm::memory {

struct SkippedRecord {
  std::uint64_t offset = 0;
  std::string reason;  // names the file, offset, episode and what was wrong
};

// Bytes that are not an intact record (a checksum that fails, a bad magic or size), with
// intact records after them: skipped on replay, left in the file.
struct DamagedRange {
  std::uint64_t offset = 0;
  std::uint64_t bytes = 0;
  std::string reason;  // names the file, offset and what was wrong
};

struct LogRecovery {
  std::size_t entries = 0;       // entry records replayed
  std::size_t resets = 0;        // reset records replayed
  std::uint64_t torn_bytes = 0;  // bytes of an incomplete final record that were cut off
  std::vector<SkippedRecord> skipped;  // intact records that could not be applied (left in the file)
  std::vector<DamagedRange> damaged;   // damaged bytes skipped (left in the file)
  std::string summary(const std::string& log_name) const;  // one line for a node's startup log
};

// ReadOnly inspects a log without changing it: a torn final record is reported, not cut off,
// and append and reset refuse.
enum class LogAccess { ReadWrite, ReadOnly };

class MemoryLog {
 public:
  // Opens (creating if needed) and replays the log. Throws uniwm::Error for a file that is not a
  // memory log (no intact record, no magic) or cannot be read or cut.
  explicit MemoryLog(std::filesystem::path path, LogAccess access = LogAccess::ReadWrite);
  ~MemoryLog();
  MemoryLog(const MemoryLog&) = delete;
  MemoryLog& operator=(const MemoryLog&) = delete;

  // Validates (finite values, K/V shapes equal, the same layers and widths as the episode's
  // earlier entries), writes, syncs, then adds to the bank. Nothing is stored when it throws.
  void append(std::uint64_t episode, const IntraStepMemory& entry, std::uint64_t request_id = 0);
  // Starts the episode's bank afresh (the history stays in the file).
  void reset(std::uint64_t episode, std::uint64_t request_id = 0);
  // Whether a request with this id (non-zero) is already in the log.
  bool applied(std::uint64_t request_id) const { return request_id != 0 && applied_.count(request_id) != 0; }

  // The episode's bank; an empty one for an unknown episode.
  const CrossStepBank& bank(std::uint64_t episode) const;
  bool knows(std::uint64_t episode) const { return banks_.count(episode) != 0; }
  std::size_t episodes() const { return banks_.size(); }
  // The steps each episode's bank holds, in order.
  std::map<std::uint64_t, std::vector<int>> steps_by_episode() const;
  const LogRecovery& recovery() const { return recovery_; }
  const std::filesystem::path& path() const { return path_; }

  // The one rule for what may be appended to an episode (steps increase; finite values; K/V
  // shapes equal; the same layers and widths as the episode's earlier entries). Rejects with
  // the step, layer and fault named; append() calls it before anything is written.
  static void validate(const IntraStepMemory& entry, const CrossStepBank* earlier);

 private:
  void write_record(std::uint32_t kind, std::uint64_t episode, std::uint64_t request_id, std::int32_t step,
                    const std::string& payload);
  void replay();
  void apply_entry(std::uint64_t episode, const char* payload, std::size_t bytes, int step, const std::string& where);

  std::filesystem::path path_;
  int fd_ = -1;
  LogAccess access_;
  std::map<std::uint64_t, CrossStepBank> banks_;
  std::set<std::uint64_t> applied_;
  LogRecovery recovery_;
};

}  // namespace uniwm::memory
