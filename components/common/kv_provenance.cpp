#include "components/common/kv_provenance.h"

#include <algorithm>
#include <cstring>

namespace uniwm::components {

namespace {

// FNV-1a style over 64-bit words (eight bytes per multiply: a 7B model's fused memory is hundreds
// of MB per call), then the tail bytes.
void mix(std::uint64_t& h, const void* data, std::size_t bytes) {
  const auto* p = static_cast<const unsigned char*>(data);
  constexpr std::uint64_t kPrime = 1099511628211ull;
  std::size_t i = 0;
  for (; i + 8 <= bytes; i += 8) {
    std::uint64_t word;
    std::memcpy(&word, p + i, 8);
    h = (h ^ word) * kPrime;
    h ^= h >> 29;  // FNV's multiply moves bits up only; fold the high ones back
  }
  for (; i < bytes; ++i) h = (h ^ p[i]) * kPrime;
}

}  // namespace

std::uint64_t kv_fingerprint(const std::vector<worldmodel::LayerKv>& layers) {
  std::uint64_t h = 1469598103934665603ull;
  for (const auto& l : layers) {
    const std::int64_t shape[4] = {l.layer, l.k.rows(), l.k.cols(), l.v.rows()};
    mix(h, shape, sizeof shape);
    mix(h, l.k.data(), sizeof(float) * static_cast<std::size_t>(l.k.size()));
    mix(h, l.v.data(), sizeof(float) * static_cast<std::size_t>(l.v.size()));
  }
  return h;
}

void KvProvenance::extracted(std::uint64_t id, const std::vector<worldmodel::LayerKv>& layers) {
  extracts_.emplace_front(kv_fingerprint(layers), id);
  if (extracts_.size() > kRemembered) extracts_.pop_back();
}

std::optional<std::uint64_t> KvProvenance::extract_of(const std::vector<worldmodel::LayerKv>& layers) const {
  const std::uint64_t f = kv_fingerprint(layers);
  const auto it = std::find_if(extracts_.begin(), extracts_.end(), [&](const auto& e) { return e.first == f; });
  if (it == extracts_.end()) return std::nullopt;
  return it->second;
}

void KvProvenance::composed(const worldmodel::AttentionMemory& memory, MemoryComposition parts) {
  composed_fingerprint_ = kv_fingerprint(memory.layers);
  composition_ = std::move(parts);
}

const MemoryComposition* KvProvenance::composition_of(const worldmodel::AttentionMemory& memory) const {
  if (composition_.empty() || composition_.size() != memory.layers.size()) return nullptr;
  return kv_fingerprint(memory.layers) == composed_fingerprint_ ? &composition_ : nullptr;
}

}  // namespace uniwm::components
