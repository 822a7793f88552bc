#pragma once
// K/V tensors on the wire: each layer's K and V over a token span become one KvBlock, split into
// chunks of at most KV_CHUNK_BYTES; the assembler rebuilds the layers of a request from blocks
// that may arrive in any order, checking every field against the others.
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include <fastdds/rtps/common/Guid.h>

#include "UniwmPubSubTypes.h"
#include "worldmodel/error.h"
#include "worldmodel/kv_cache.h"

namespace uniwm::components {

struct KvBlockInfo {
  std::uint64_t request_id = 0;
  std::uint64_t episode = 0;
  int step = 0;
  int span_offset = 0;
  int heads = 1;                           // K/V heads of the model (head_dim = width / heads)
  std::uint8_t dtype = uniwm::msg::DTYPE_F32;  // F16 halves the bytes and is lossy
};

std::vector<uniwm::msg::KvBlock> to_blocks(const std::vector<worldmodel::LayerKv>& layers, const KvBlockInfo& info,
                                           std::size_t chunk_bytes = uniwm::msg::KV_CHUNK_BYTES);

// Bit for bit: the same layers, shapes and every K and V value.
bool same_kv(const std::vector<worldmodel::LayerKv>& a, const std::vector<worldmodel::LayerKv>& b);

// Thrown by KvAssembler::take when a request's blocks did not all arrive in time (lost to a
// reader that matched late, or the client died): the request may be re-issued.
class IncompleteBlocks : public Error {
 public:
  using Error::Error;
};

// A participant's GUID prefix as one number: who sent a sample, for fairness and budgets.
std::uint64_t participant_key(const eprosima::fastrtps::rtps::GUID_t& guid);

// Bounds on one block a server accepts (what a 7B model's span needs, with room to spare).
inline constexpr std::uint32_t kMaxBlocks = 4096;
inline constexpr std::int32_t kMaxBlockTokens = 65536, kMaxBlockHeads = 1024, kMaxBlockHeadDim = 1024;

class KvAssembler {
 public:
  // At most max_pending requests' blocks, holding at most budget_bytes of decoded K/V.
  explicit KvAssembler(std::size_t max_pending = 64, std::uint64_t budget_bytes = std::uint64_t{8} << 30)
      : max_pending_(max_pending), budget_bytes_(budget_bytes) {}

  // Never throws: a block that is inconsistent, out of bounds or past the budget marks its
  // request with an error, which take() reports. Requests are told apart by sender and id, so
  // that another participant reusing an id cannot touch a request's blocks; `sender` also
  // groups requests for the budgets (0: the high 32 bits of the request id stand for it).
  void add(const uniwm::msg::KvBlock& block, std::uint64_t sender = 0);
  // Whether take(request_id, count, sender) would return at once.
  bool ready(std::uint64_t request_id, std::uint32_t count, std::uint64_t sender = 0);
  std::size_t held_bytes();  // decoded K/V of the pending requests
  std::size_t pending();     // requests with blocks held
  // Waits until all `count` blocks of the request are complete. Throws uniwm::Error naming the
  // block and field when one is inconsistent, IncompleteBlocks on timeout. Forgets the request afterwards.
  std::vector<worldmodel::LayerKv> take(std::uint64_t request_id, std::uint32_t count, std::chrono::milliseconds timeout,
                                        std::uint64_t sender = 0);
  void forget(std::uint64_t request_id, std::uint64_t sender = 0);

 private:
  struct BlockShape {
    std::uint64_t total_bytes = 0;
    std::uint32_t chunks = 0;
    std::int32_t layer = 0, tokens = 0, heads = 0, head_dim = 0;
    std::uint8_t dtype = 0;
    std::uint32_t block_count = 0;
    bool operator==(const BlockShape&) const = default;
  };
  struct Block {
    BlockShape shape;                    // of the first chunk seen; later chunks must agree
    worldmodel::LayerKv kv;              // chunks are decoded straight into place
    std::vector<bool> have;
    std::uint32_t received = 0;
    std::uint64_t bytes = 0;             // of kv
  };
  struct Pending {
    std::map<std::uint32_t, Block> blocks;
    std::string error;
    std::uint64_t order = 0;
    std::uint64_t bytes = 0;             // of its blocks
    std::uint64_t sender = 0;
  };
  using Key = std::pair<std::uint64_t, std::uint64_t>;  // sender, request id
  using PendingMap = std::map<Key, Pending>;
  static Key key_of(std::uint64_t request_id, std::uint64_t sender) { return {sender ? sender : request_id >> 32, request_id}; }
  static bool complete(const Pending& p, std::uint32_t count);
  void drop(PendingMap::iterator it);
  // Frees room for `bytes` more (other clients' pending requests, heaviest client first); false if it cannot.
  bool make_room(const Key& request, std::uint64_t bytes);
  // Past max_pending requests: the oldest of the sender with the most pending goes.
  void drop_one_of_the_busiest_sender();

  std::size_t max_pending_;
  std::uint64_t budget_bytes_;
  std::uint64_t held_bytes_ = 0;
  std::mutex mutex_;
  std::condition_variable cv_;
  PendingMap pending_;
  std::uint64_t counter_ = 0;
};

}  // namespace uniwm::components
