#include "worldmodel/prefix_cache.h"

#include <algorithm>
#include <limits>
#include <set>

#include "worldmodel/layers.h"

namespace uniwm::worldmodel {

int memory_free_positions(const AttentionMemory* memory) {
  if (!memory || memory->layers.empty()) return std::numeric_limits<int>::max();  // no memory layer: the plain pass
  if (memory->published_quirks) return 0;
  return std::max(0, memory->query_begin);
}

int PrefixCache::reusable(const Slot& slot, std::span<const int> prompt, const AttentionMemory* memory) {
  const auto shared = std::mismatch(slot.tokens.begin(), slot.tokens.end(), prompt.begin(), prompt.end()).first - slot.tokens.begin();
  const int n = std::min({static_cast<int>(shared), slot.clean, memory_free_positions(memory), static_cast<int>(prompt.size()) - kMinRunTokens});
  return std::max(n, 0) / kAttentionQueryBlock * kAttentionQueryBlock;  // resumed on an attention block boundary
}

void PrefixCache::make_room_for_handle(std::uint64_t handle) {
  std::set<std::uint64_t> handles;
  for (const Slot& s : slots_) handles.insert(s.handle);
  if (handles.contains(handle) || static_cast<int>(handles.size()) < max_handles_) return;
  // The handle used least recently (by its newest slot) goes whole.
  std::uint64_t oldest = 0, oldest_use = std::numeric_limits<std::uint64_t>::max();
  for (std::uint64_t h : handles) {
    std::uint64_t newest = 0;
    for (const Slot& s : slots_)
      if (s.handle == h) newest = std::max(newest, s.last_use);
    if (newest < oldest_use) oldest_use = newest, oldest = h;
  }
  release(oldest);
}

PrefixCache::Slot& PrefixCache::slot_for(std::uint64_t handle, const ModelConfig& config, std::span<const int> prompt,
                                         const AttentionMemory* memory, int capacity) {
  Slot* best = nullptr;
  Slot* least_recent = nullptr;
  int best_reuse = -1, count = 0;
  for (Slot& s : slots_) {
    if (s.handle != handle) continue;
    ++count;
    if (const int r = reusable(s, prompt, memory); r > best_reuse) best_reuse = r, best = &s;
    if (!least_recent || s.last_use < least_recent->last_use) least_recent = &s;
  }
  if (best && best_reuse > 0) return *best;
  if (count > 0 && count >= slots_per_handle_) return *least_recent;  // nothing to reuse, no room: the oldest slot
  make_room_for_handle(handle);
  slots_.push_back(Slot{handle, {}, 0, std::make_unique<KvCache>(config, capacity), 0});
  return slots_.back();
}

PrefixCache::Lease PrefixCache::acquire(std::uint64_t handle, const ModelConfig& config, std::span<const int> prompt,
                                        const AttentionMemory* memory, int capacity) {
  // A run that memory reaches from its first block on would leave nothing reusable: it takes the
  // scratch cache and leaves the slots to runs that will.
  if (handle == kNoPrefixHandle || memory_free_positions(memory) < kAttentionQueryBlock) {
    if (!scratch_.cache || scratch_.cache->capacity() < capacity) scratch_.cache = std::make_unique<KvCache>(config, capacity);
    scratch_.cache->clear();
    last_reused_ = 0;
    return Lease(&scratch_, 0);
  }
  Slot& s = slot_for(handle, config, prompt, memory, capacity);
  const int reused = reusable(s, prompt, memory);
  s.cache->truncate(std::min(reused, s.cache->length()));
  s.cache->ensure_capacity(capacity);
  s.tokens.resize(static_cast<std::size_t>(s.cache->length()));
  s.clean = std::min(s.clean, s.cache->length());
  s.last_use = ++uses_;
  last_reused_ = s.cache->length();
  return Lease(&s, s.cache->length());
}

void PrefixCache::keep(const Lease& lease, std::span<const int> prompt, const AttentionMemory* memory) {
  Slot& s = *lease.slot_;
  if (&s == &scratch_ || s.cache->length() < static_cast<int>(prompt.size())) return;
  s.tokens.assign(prompt.begin(), prompt.end());
  s.clean = std::min(static_cast<int>(prompt.size()), memory_free_positions(memory));
  // A slot keeps in memory only what a later prompt may reuse (a 7B prompt's K/V take about
  // 1 MiB a token: after an action prompt with memory, a third of its cache), when that frees a
  // quarter of it or more; the next run grows it again.
  const int kept = s.clean / kAttentionQueryBlock * kAttentionQueryBlock;
  if (4 * (s.cache->capacity() - kept) >= s.cache->capacity()) {
    s.cache->shrink_to(kept);
    s.tokens.resize(static_cast<std::size_t>(s.cache->length()));
  }
}

long PrefixCache::held_positions() const {
  long n = 0;
  for (const Slot& s : slots_) n += s.cache->capacity();
  return n;
}

void PrefixCache::release(std::uint64_t handle) {
  slots_.remove_if([&](const Slot& s) { return s.handle == handle; });
}

}  // namespace uniwm::worldmodel
