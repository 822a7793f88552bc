#include "components/common/kv_blocks.h"

#include <Eigen/Core>
#include <algorithm>
#include <cstring>
#include <sys/mman.h>

#include "worldmodel/error.h"

namespace uniwm::components {

using worldmodel::LayerKv;
using worldmodel::RowMatrix;

namespace {

std::size_t element_bytes(std::uint8_t dtype) {
  if (dtype == uniwm::msg::DTYPE_F32) return 4;
  if (dtype == uniwm::msg::DTYPE_F16) return 2;
  throw Error("KV block: unknown dtype " + std::to_string(dtype));
}

// The block's bytes are K then V, each row-major; a chunk is the element range [first, first + n)
// of that concatenation, so chunks are encoded from and decoded into the matrices directly.
template <class Visit>
void for_each_part(std::size_t first, std::size_t n, std::size_t half_elements, Visit&& visit) {
  if (first < half_elements) {
    const std::size_t in_k = std::min(n, half_elements - first);
    visit(false, first, in_k, 0);
    if (in_k < n) visit(true, 0, n - in_k, in_k);
  } else {
    visit(true, first - half_elements, n, 0);
  }
}

void encode(const float* in, std::size_t n, std::uint8_t dtype, std::uint8_t* out) {
  if (n == 0) return;
  if (dtype == uniwm::msg::DTYPE_F32) {
    std::memcpy(out, in, sizeof(float) * n);
    return;
  }
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::half h(in[i]);
    std::memcpy(out + 2 * i, &h, 2);
  }
}

// Decodes and reports whether every value is finite (checked while the range is in cache).
bool decode(const std::uint8_t* in, std::size_t n, std::uint8_t dtype, float* out) {
  if (n == 0) return true;  // an empty chunk may have no buffer at all
  if (dtype == uniwm::msg::DTYPE_F32) {
    std::memcpy(out, in, sizeof(float) * n);
  } else {
    for (std::size_t i = 0; i < n; ++i) {
      Eigen::half h;
      std::memcpy(&h, in + 2 * i, 2);
      out[i] = static_cast<float>(h);
    }
  }
  return Eigen::Map<const Eigen::ArrayXf>(out, static_cast<Eigen::Index>(n)).allFinite();
}

// Large receive buffers are touched for the first time by the copy: asking for transparent huge
// pages turns thousands of page faults per block into a few.
void prefer_huge_pages(float* data, std::size_t bytes) {
  constexpr std::uintptr_t kHuge = 2u << 20;
  if (bytes < 2 * kHuge) return;
  const auto begin = (reinterpret_cast<std::uintptr_t>(data) + kHuge - 1) & ~(kHuge - 1);
  const auto end = (reinterpret_cast<std::uintptr_t>(data) + bytes) & ~(kHuge - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
}

}  // namespace

bool same_kv(const std::vector<LayerKv>& a, const std::vector<LayerKv>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const auto& x = a[i];
    const auto& y = b[i];
    if (x.layer != y.layer || x.k.rows() != y.k.rows() || x.k.cols() != y.k.cols() || x.v.rows() != y.v.rows() ||
        x.v.cols() != y.v.cols())
      return false;
    if (std::memcmp(x.k.data(), y.k.data(), sizeof(float) * x.k.size()) != 0 ||
        std::memcmp(x.v.data(), y.v.data(), sizeof(float) * x.v.size()) != 0)
      return false;
  }
  return true;
}

std::vector<uniwm::msg::KvBlock> to_blocks(const std::vector<LayerKv>& layers, const KvBlockInfo& info, std::size_t chunk_bytes) {
  if (chunk_bytes == 0 || chunk_bytes > uniwm::msg::KV_CHUNK_BYTES) throw Error("KV block: chunk size out of range");
  const std::size_t eb = element_bytes(info.dtype);
  if (chunk_bytes % sizeof(float) != 0) throw Error("KV block: chunk size must be a multiple of 4 bytes");
  std::vector<uniwm::msg::KvBlock> out;
  for (std::size_t i = 0; i < layers.size(); ++i) {
    const LayerKv& l = layers[i];
    if (l.k.rows() != l.v.rows() || l.k.cols() != l.v.cols())
      throw Error("KV block: layer " + std::to_string(l.layer) + " has K and V of different shapes");
    if (info.heads <= 0 || l.k.cols() % info.heads != 0)
      throw Error("KV block: layer " + std::to_string(l.layer) + " width " + std::to_string(l.k.cols()) +
                  " is not a multiple of " + std::to_string(info.heads) + " heads");
    const std::size_t half = static_cast<std::size_t>(l.k.size());
    const std::size_t total = 2 * half * eb;
    const std::uint32_t chunks = static_cast<std::uint32_t>(std::max<std::size_t>(1, (total + chunk_bytes - 1) / chunk_bytes));
    for (std::uint32_t c = 0; c < chunks; ++c) {
      uniwm::msg::KvBlock b;
      b.request_id(info.request_id);
      b.block_index(static_cast<std::uint32_t>(i));
      b.block_count(static_cast<std::uint32_t>(layers.size()));
      b.episode(info.episode);
      b.step(info.step);
      b.layer(l.layer);
      b.span_offset(info.span_offset);
      b.tokens(static_cast<std::int32_t>(l.k.rows()));
      b.heads(info.heads);
      b.head_dim(static_cast<std::int32_t>(l.k.cols() / info.heads));
      b.dtype(info.dtype);
      b.chunk(c);
      b.chunks(chunks);
      b.total_bytes(total);
      const std::size_t from = static_cast<std::size_t>(c) * chunk_bytes;
      const std::size_t to = std::min(total, from + chunk_bytes);
      b.chunk_offset(from);
      auto& payload = b.payload();
      if (info.dtype == uniwm::msg::DTYPE_F32) {  // appended from the matrices: no zero fill first
        payload.reserve(to - from);
        for_each_part(from / eb, (to - from) / eb, half, [&](bool is_v, std::size_t at, std::size_t n, std::size_t) {
          const auto* src = reinterpret_cast<const std::uint8_t*>((is_v ? l.v.data() : l.k.data()) + at);
          payload.insert(payload.end(), src, src + n * eb);
        });
      } else {
        payload.resize(to - from);
        for_each_part(from / eb, (to - from) / eb, half, [&](bool is_v, std::size_t at, std::size_t n, std::size_t done) {
          encode((is_v ? l.v.data() : l.k.data()) + at, n, info.dtype, payload.data() + done * eb);
        });
      }
      out.push_back(std::move(b));
    }
  }
  return out;
}

std::uint64_t participant_key(const eprosima::fastrtps::rtps::GUID_t& guid) {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a over the 12 prefix bytes
  for (auto byte : guid.guidPrefix.value) h = (h ^ byte) * 1099511628211ull;
  return h;
}

void KvAssembler::add(const uniwm::msg::KvBlock& b, std::uint64_t sender) {
  {
    std::lock_guard lock(mutex_);
    const Key request = key_of(b.request_id(), sender);
    Pending& p = pending_[request];
    if (p.order == 0) p.order = ++counter_, p.sender = request.first;
    const std::string name = "KV block " + std::to_string(b.block_index()) + " (layer " + std::to_string(b.layer()) +
                             ") of request " + std::to_string(b.request_id());
    auto fail = [&](const std::string& why) {
      if (p.error.empty()) p.error = name + ": " + why;
    };
    std::size_t eb = 0;
    try {
      eb = element_bytes(b.dtype());
    } catch (const Error& e) {
      fail(e.what());
    }
    const std::uint64_t expect = 2ull * eb * static_cast<std::uint64_t>(std::max(0, b.tokens())) *
                                 static_cast<std::uint64_t>(std::max(0, b.heads())) * static_cast<std::uint64_t>(std::max(0, b.head_dim()));
    if (!eb) {
    } else if (b.tokens() <= 0 || b.heads() <= 0 || b.head_dim() <= 0) {
      fail("tokens, heads and head_dim must be positive");
    } else if (b.total_bytes() != expect) {
      fail("total_bytes " + std::to_string(b.total_bytes()) + " does not match 2 x tokens x heads x head_dim x " + std::to_string(eb));
    } else if (b.chunks() == 0 || b.chunk() >= b.chunks()) {
      fail("chunk " + std::to_string(b.chunk()) + " of " + std::to_string(b.chunks()));
    } else if (b.chunks() > b.total_bytes() / eb) {
      // Every chunk holds at least one element; a larger count would only make the server keep a
      // large record of chunks that can never come (found by the fuzzer: one small message, 4e9).
      fail("chunks " + std::to_string(b.chunks()) + " exceed the block's " + std::to_string(b.total_bytes() / eb) + " elements");
    } else if (b.chunk_offset() > b.total_bytes() || b.payload().size() > b.total_bytes() - b.chunk_offset()) {
      // (Not offset + size > total: an offset near 2^64 wraps that sum, and the chunk would be
      // written far outside the block; found by the fuzzer.)
      fail("chunk payload runs past total_bytes");
    } else if (b.chunk_offset() % eb != 0 || b.payload().size() % eb != 0) {
      fail("chunk does not hold whole elements");
    } else if (b.block_index() >= b.block_count()) {
      fail("block_index beyond block_count");
    } else if (b.block_count() > kMaxBlocks || b.tokens() > kMaxBlockTokens || b.heads() > kMaxBlockHeads || b.head_dim() > kMaxBlockHeadDim) {
      fail("block_count, tokens, heads or head_dim past this server's bounds (" + std::to_string(kMaxBlocks) + ", " +
           std::to_string(kMaxBlockTokens) + ", " + std::to_string(kMaxBlockHeads) + ", " + std::to_string(kMaxBlockHeadDim) + ")");
    } else if (!p.blocks.count(b.block_index()) && !make_room(request, sizeof(float) * b.total_bytes() / eb)) {
      fail("its " + std::to_string(b.total_bytes()) + " bytes do not fit the server's K/V budget of " + std::to_string(budget_bytes_));
    } else {
      Block& blk = p.blocks[b.block_index()];
      if (blk.have.empty()) {
        blk.shape = {b.total_bytes(), b.chunks(), b.layer(), b.tokens(), b.heads(), b.head_dim(), b.dtype(), b.block_count()};
        blk.kv.layer = b.layer();
        const int width = b.heads() * b.head_dim();
        try {
          blk.kv.k.resize(b.tokens(), width);
          blk.kv.v.resize(b.tokens(), width);
        } catch (const std::bad_alloc&) {
          blk.kv = {};
          fail("cannot allocate its " + std::to_string(b.total_bytes()) + " bytes");
          p.blocks.erase(b.block_index());
          return;
        }
        prefer_huge_pages(blk.kv.k.data(), sizeof(float) * static_cast<std::size_t>(blk.kv.k.size()));
        prefer_huge_pages(blk.kv.v.data(), sizeof(float) * static_cast<std::size_t>(blk.kv.v.size()));
        blk.have.assign(b.chunks(), false);
        blk.bytes = 2 * sizeof(float) * static_cast<std::size_t>(blk.kv.k.size());
        p.bytes += blk.bytes;
        held_bytes_ += blk.bytes;
      }
      const BlockShape seen{b.total_bytes(), b.chunks(), b.layer(), b.tokens(), b.heads(), b.head_dim(), b.dtype(), b.block_count()};
      if (!(seen == blk.shape)) {
        fail("chunks disagree on the block's shape");
      } else if (!blk.have[b.chunk()]) {
        bool finite = true;
        const std::uint8_t* src = b.payload().data();
        for_each_part(b.chunk_offset() / eb, b.payload().size() / eb, static_cast<std::size_t>(blk.kv.k.size()),
                      [&](bool is_v, std::size_t at, std::size_t n, std::size_t done) {
                        finite &= decode(src + done * eb, n, b.dtype(), (is_v ? blk.kv.v.data() : blk.kv.k.data()) + at);
                      });
        if (!finite) fail("holds NaN or Inf");
        blk.have[b.chunk()] = true;
        ++blk.received;
      }
    }
    // Bounded memory: requests nobody takes (a client that died, or one flooding the server)
    // are dropped, the oldest of whoever has the most pending first.
    while (pending_.size() > max_pending_) drop_one_of_the_busiest_sender();
  }
  cv_.notify_all();
}

void KvAssembler::drop(PendingMap::iterator it) {
  held_bytes_ -= it->second.bytes;
  pending_.erase(it);
}

void KvAssembler::drop_one_of_the_busiest_sender() {
  std::map<std::uint64_t, std::size_t> by_client;
  for (const auto& [k, p] : pending_) ++by_client[p.sender];
  const auto busiest = std::max_element(by_client.begin(), by_client.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
  auto victim = pending_.end();
  for (auto it = pending_.begin(); it != pending_.end(); ++it)
    if (it->second.sender == busiest->first && (victim == pending_.end() || it->second.order < victim->second.order)) victim = it;
  drop(victim);
}

bool KvAssembler::make_room(const Key& request, std::uint64_t bytes) {
  if (bytes > budget_bytes_) return false;
  // Over budget: the pending requests of the sender holding the most go first, oldest first, so
  // that one client flooding the server cannot push out another's blocks.
  while (held_bytes_ + bytes > budget_bytes_) {
    std::map<std::uint64_t, std::uint64_t> by_client;
    for (const auto& [k, p] : pending_)
      if (k != request) by_client[p.sender] += p.bytes;
    if (by_client.empty()) return false;
    const auto heaviest = std::max_element(by_client.begin(), by_client.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
    if (heaviest->second == 0) return false;
    auto victim = pending_.end();
    for (auto it = pending_.begin(); it != pending_.end(); ++it)
      if (it->first != request && it->second.sender == heaviest->first && it->second.bytes > 0 &&
          (victim == pending_.end() || it->second.order < victim->second.order))
        victim = it;
    drop(victim);
  }
  return true;
}

bool KvAssembler::ready(std::uint64_t id, std::uint32_t count, std::uint64_t sender) {
  if (count == 0) return true;
  std::lock_guard lock(mutex_);
  auto it = pending_.find(key_of(id, sender));
  return it != pending_.end() && complete(it->second, count);
}

std::size_t KvAssembler::held_bytes() {
  std::lock_guard lock(mutex_);
  return held_bytes_;
}

std::size_t KvAssembler::pending() {
  std::lock_guard lock(mutex_);
  return pending_.size();
}

bool KvAssembler::complete(const Pending& p, std::uint32_t count) {
  if (!p.error.empty()) return true;
  if (p.blocks.size() != count) return false;
  for (const auto& [i, b] : p.blocks)
    if (b.received != b.have.size()) return false;
  return true;
}

std::vector<LayerKv> KvAssembler::take(std::uint64_t id, std::uint32_t count, std::chrono::milliseconds timeout, std::uint64_t sender) {
  if (count == 0) return {};
  const Key request = key_of(id, sender);
  std::unique_lock lock(mutex_);
  const bool done = cv_.wait_for(lock, timeout, [&] {
    auto it = pending_.find(request);
    return it != pending_.end() && complete(it->second, count);
  });
  if (!done) {
    if (auto it = pending_.find(request); it != pending_.end()) drop(it);
    throw IncompleteBlocks("KV blocks of request " + std::to_string(id) + ": not all " + std::to_string(count) + " arrived in time");
  }
  Pending p = std::move(pending_.at(request));
  drop(pending_.find(request));
  lock.unlock();
  if (!p.error.empty()) throw Error(p.error);
  std::vector<LayerKv> out;
  out.reserve(p.blocks.size());
  for (auto& [i, b] : p.blocks) out.push_back(std::move(b.kv));
  return out;
}

void KvAssembler::forget(std::uint64_t id, std::uint64_t sender) {
  std::lock_guard lock(mutex_);
  if (auto it = pending_.find(key_of(id, sender)); it != pending_.end()) drop(it);
}

}  // namespace uniwm::components
