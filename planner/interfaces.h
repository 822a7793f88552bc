#pragma once
// What the rollout loop needs from the backbone and the memory store. In-process
// implementations live in local_components.h; DDS-backed remote ones implement the same
// interfaces, so the loop runs unchanged in one process or across machines.
#include <cstdint>
#include <span>
#include <vector>

#include "memory/hierarchical_memory.h"
#include "worldmodel/generation.h"

namespace uniwm::planner {

enum class Role { Action, Image };

class Backbone {
 public:
  virtual ~Backbone() = default;
  // Runs `prompt` from position 0 without memory and returns the K/V of `span` at `layers`;
  // published_quirks: as memory_bank.py's initialisation pass computes them (un-normed keys,
  // see worldmodel::AttentionMemory::published_quirks).
  virtual std::vector<worldmodel::LayerKv> extract(std::span<const int> prompt, worldmodel::Segment span, std::span<const int> layers,
                                                   bool published_quirks) = 0;
  // Runs `prompt` (attending to `memory` when given) and decodes the role's constrained output:
  // one bin per action dimension or Stop; or <boi>, the image codes, <eoi>. `decoding` is
  // whole in every call: an implementation keeps no decoding settings of its own.
  virtual std::vector<int> generate(std::span<const int> prompt, Role role, const worldmodel::DecodingSettings& decoding,
                                    const worldmodel::AttentionMemory* memory) = 0;
  // The calls that follow belong to `handle` (an episode; 0: none): a backbone may keep their
  // prompts' K/V and run only what a later prompt adds to the prefix it shares with the last
  // one, with the same outputs as running it whole (worldmodel::PrefixCache). One that does not
  // know the handle (a restarted or replaced one) recomputes; release() says the episode ended.
  virtual void use_prefix_handle(std::uint64_t handle) { (void)handle; }
  virtual void release_prefix_handle(std::uint64_t handle) { (void)handle; }
};

class MemoryStore {
 public:
  virtual ~MemoryStore() = default;
  virtual void reset(std::uint64_t episode) = 0;
  virtual worldmodel::AttentionMemory fuse(std::uint64_t episode, const memory::IntraStepMemory& current) = 0;
  virtual void append(std::uint64_t episode, const memory::IntraStepMemory& entry) = 0;
};

}  // namespace uniwm::planner
