#pragma once
// The K/V of an episode's earlier prompts, kept for reuse: within an episode every prompt starts
// with the same instruction, start and goal views, so a later prompt runs only what follows the
// longest prefix it shares with one kept under the same handle. A handle keeps a few prompts
// (slots), as an episode alternates kinds of prompts (memory extraction and action, view) that
// share little with each other and much with their predecessors of the same kind. Only
// positions memory cannot reach are reused (AttentionMemory reaches its query span onward), and
// the part that is run starts on an attention block boundary (kAttentionQueryBlock) and is at
// least kMinRunTokens long, so it takes the same kernels as running the whole prompt: outputs
// are bit-identical to recomputing (tests/worldmodel/prefix_cache_test.cpp). A handle this cache
// does not know (a restarted backbone) simply reuses nothing, and a run that memory reaches from
// its start keeps nothing (there would be nothing to reuse).
#include <cstdint>
#include <list>
#include <memory>
#include <span>
#include <vector>

#include "worldmodel/kv_cache.h"
#include "worldmodel/model_config.h"

namespace uniwm::worldmodel {

// Handle 0: no reuse, nothing kept.
inline constexpr std::uint64_t kNoPrefixHandle = 0;

// How many leading positions of a prompt run with `memory` compute as without it: all of them
// without memory (or with no memory layer), those before its query span otherwise, none with the
// published code's arithmetic (which needs a pass from position 0).
int memory_free_positions(const AttentionMemory* memory);

class PrefixCache {
 public:
  // The fewest prompt tokens a reusing call runs: more than the decode kernels' rows, so the rest
  // of the prompt goes through the same matrix products as the whole prompt would.
  static constexpr int kMinRunTokens = 8;

  // At most `max_handles` handles with `slots_per_handle` prompts each (a 7B prompt's K/V in F32
  // is about 1 MiB a token); the least recently used go first.
  explicit PrefixCache(int max_handles = 2, int slots_per_handle = 2) : max_handles_(max_handles), slots_per_handle_(slots_per_handle) {}

 private:
  struct Slot {
    std::uint64_t handle = kNoPrefixHandle;
    std::vector<int> tokens;  // the prompt whose K/V the cache holds
    int clean = 0;            // its leading positions computed as without memory
    std::unique_ptr<KvCache> cache;
    std::uint64_t last_use = 0;
  };

 public:
  class Lease {
   public:
    KvCache& cache() const { return *slot_->cache; }  // holds positions [0, reused()) of the prompt
    int reused() const { return reused_; }

   private:
    friend class PrefixCache;
    Lease(Slot* slot, int reused) : slot_(slot), reused_(reused) {}
    Slot* slot_;
    int reused_;
  };
  // A cache for running `prompt` under `handle`, with room for `capacity` positions, holding the
  // longest prefix that may be reused when the run attends to `memory`. Until keep() the slot
  // holds only that prefix (a run that fails leaves nothing stale).
  Lease acquire(std::uint64_t handle, const ModelConfig& config, std::span<const int> prompt, const AttentionMemory* memory,
                int capacity);
  // After a run of `prompt` with `memory` into the lease's cache: its K/V are kept.
  void keep(const Lease& lease, std::span<const int> prompt, const AttentionMemory* memory);
  // Drops a handle's K/V (an episode ended).
  void release(std::uint64_t handle);

  // Positions reused by the last acquire (diagnostics and tests).
  int last_reused() const { return last_reused_; }
  // Positions the slots have room for, all handles together (their memory: times 2 kv_dim
  // floats a layer).
  long held_positions() const;

 private:
  // How much of `prompt` the slot may give.
  static int reusable(const Slot& slot, std::span<const int> prompt, const AttentionMemory* memory);
  Slot& slot_for(std::uint64_t handle, const ModelConfig& config, std::span<const int> prompt, const AttentionMemory* memory,
                 int capacity);
  void make_room_for_handle(std::uint64_t handle);

  int max_handles_, slots_per_handle_;
  std::list<Slot> slots_;  // nodes stay put: leases point at them
  Slot scratch_;           // handle 0's cache, never reused
  std::uint64_t uses_ = 0;
  int last_reused_ = 0;
};

}  // namespace uniwm::worldmodel
