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

class KvAssembler {
 public:
  explicit KvAssembler(std::size_t max_pending = 64) : max_pending_(max_pending) {}

  void add(const uniwm::msg::KvBlock& block);
  // Waits until all `count` blocks of the request are complete. Throws uniwm::Error naming the
  // block and field when one is inconsistent, IncompleteBlocks on timeout. Forgets the request afterwards.
  std::vector<worldmodel::LayerKv> take(std::uint64_t request_id, std::uint32_t count, std::chrono::milliseconds timeout);
  void forget(std::uint64_t request_id);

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
  };
  struct Pending {
    std::map<std::uint32_t, Block> blocks;
    std::string error;
    std::uint64_t order = 0;
  };
  static bool complete(const Pending& p, std::uint32_t count);

  std::size_t max_pending_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::map<std::uint64_t, Pending> pending_;
  std::uint64_t counter_ = 0;
};

}  // namespace uniwm::components
