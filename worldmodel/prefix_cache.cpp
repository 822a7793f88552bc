#include "worldmodel/prefix_cache.h"

#include <algorithm>
#include <limits>

namespace uniwm::worldmodel {

int memory_free_positions(const AttentionMemory* memory) {
  if (!memory || memory->layers.empty()) return std::numeric_limits<int>::max();  // no memory layer: the plain pass
  if (memory->published_quirks) return 0;
  return std::max(0, memory->query_begin);
}

PrefixCache::Entry& PrefixCache::entry_for(std::uint64_t handle, const ModelConfig& config, int capacity) {
  if (handle == kNoPrefixHandle) {
    scratch_.tokens.clear();
    scratch_.clean = 0;
    if (!scratch_.cache || scratch_.cache->capacity() < capacity) scratch_.cache = std::make_unique<KvCache>(config, capacity);
    return scratch_;
  }
  auto it = std::find_if(entries_.begin(), entries_.end(), [&](const Entry& e) { return e.handle == handle; });
  if (it == entries_.end()) {
    if (static_cast<int>(entries_.size()) >= max_handles_) {  // the least recently used handle goes
      entries_.erase(std::min_element(entries_.begin(), entries_.end(), [](const Entry& a, const Entry& b) { return a.last_use < b.last_use; }));
    }
    entries_.push_back(Entry{handle, {}, 0, std::make_unique<KvCache>(config, capacity), 0});
    it = entries_.end() - 1;
  }
  it->last_use = ++uses_;
  return *it;
}

PrefixCache::Lease PrefixCache::acquire(std::uint64_t handle, const ModelConfig& config, std::span<const int> prompt,
                                        const AttentionMemory* memory, int capacity) {
  Entry& e = entry_for(handle, config, capacity);
  const auto shared = std::mismatch(e.tokens.begin(), e.tokens.end(), prompt.begin(), prompt.end()).first - e.tokens.begin();
  int reused = std::min({static_cast<int>(shared), e.clean, memory_free_positions(memory), static_cast<int>(prompt.size()) - kMinRunTokens});
  reused = std::max(reused, 0);
  e.cache->truncate(std::min(reused, e.cache->length()));
  e.cache->ensure_capacity(capacity);
  e.tokens.resize(static_cast<std::size_t>(e.cache->length()));
  e.clean = std::min(e.clean, e.cache->length());
  last_reused_ = e.cache->length();
  return {e.cache.get(), e.cache->length()};
}

void PrefixCache::keep(std::uint64_t handle, std::span<const int> prompt, const AttentionMemory* memory) {
  if (handle == kNoPrefixHandle) return;
  auto it = std::find_if(entries_.begin(), entries_.end(), [&](const Entry& e) { return e.handle == handle; });
  if (it == entries_.end() || it->cache->length() < static_cast<int>(prompt.size())) return;
  it->tokens.assign(prompt.begin(), prompt.end());
  it->clean = std::min(static_cast<int>(prompt.size()), memory_free_positions(memory));
}

void PrefixCache::release(std::uint64_t handle) {
  std::erase_if(entries_, [&](const Entry& e) { return e.handle == handle; });
}

}  // namespace uniwm::worldmodel
