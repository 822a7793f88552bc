#pragma once
// Which K/V a remote backbone still holds, so that a planner names it instead of sending it
// back: the backbone client notes every extract under its request id; the memory-store client,
// applying a fusion plan to its copy of the acknowledged entries, notes how each fused layer was
// composed (row blocks: factor times a layer of an extract). Identity is by content (a 64-bit
// hash of shapes and bytes), so the rollout's interfaces and the memory library carry no
// transport ids. A memory the registry cannot account for travels in full.
#include <cstdint>
#include <deque>
#include <optional>
#include <vector>

#include "worldmodel/kv_cache.h"

namespace uniwm::components {

// One row block of a fused memory layer: `factor` times the values of extract `origin` at that layer.
struct MemoryPart {
  std::uint64_t origin = 0;
  float factor = 1.0f;
};
using MemoryComposition = std::vector<std::vector<MemoryPart>>;  // per memory layer, its blocks in order

std::uint64_t kv_fingerprint(const std::vector<worldmodel::LayerKv>& layers);

class KvProvenance {
 public:
  // The backbone answered extract request `id` with these layers.
  void extracted(std::uint64_t id, const std::vector<worldmodel::LayerKv>& layers);
  // The extract that produced exactly these layers, if still remembered.
  std::optional<std::uint64_t> extract_of(const std::vector<worldmodel::LayerKv>& layers) const;
  // A fused memory and how it was composed.
  void composed(const worldmodel::AttentionMemory& memory, MemoryComposition parts);
  // The composition of exactly this memory (the last one noted), if any.
  const MemoryComposition* composition_of(const worldmodel::AttentionMemory& memory) const;

 private:
  static constexpr std::size_t kRemembered = 256;  // extracts; a fusion names the last top_k + 1 or so
  std::deque<std::pair<std::uint64_t, std::uint64_t>> extracts_;  // (fingerprint, id), newest first
  std::uint64_t composed_fingerprint_ = 0;
  MemoryComposition composition_;
};

}  // namespace uniwm::components
