#include "components/common/kv_blocks.h"

#include <Eigen/Core>
#include <algorithm>
#include <cstring>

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

void put(const RowMatrix& m, std::uint8_t dtype, std::uint8_t* out) {
  if (dtype == uniwm::msg::DTYPE_F32) {
    std::memcpy(out, m.data(), sizeof(float) * m.size());
    return;
  }
  for (Eigen::Index i = 0; i < m.size(); ++i) {
    const Eigen::half h(m.data()[i]);
    std::memcpy(out + 2 * i, &h, 2);
  }
}

void get(RowMatrix& m, std::uint8_t dtype, const std::uint8_t* in) {
  if (dtype == uniwm::msg::DTYPE_F32) {
    std::memcpy(m.data(), in, sizeof(float) * m.size());
    return;
  }
  for (Eigen::Index i = 0; i < m.size(); ++i) {
    Eigen::half h;
    std::memcpy(&h, in + 2 * i, 2);
    m.data()[i] = static_cast<float>(h);
  }
}

}  // namespace

std::vector<uniwm::msg::KvBlock> to_blocks(const std::vector<LayerKv>& layers, const KvBlockInfo& info, std::size_t chunk_bytes) {
  if (chunk_bytes == 0 || chunk_bytes > uniwm::msg::KV_CHUNK_BYTES) throw Error("KV block: chunk size out of range");
  std::vector<uniwm::msg::KvBlock> out;
  const std::size_t eb = element_bytes(info.dtype);
  for (std::size_t i = 0; i < layers.size(); ++i) {
    const LayerKv& l = layers[i];
    if (l.k.rows() != l.v.rows() || l.k.cols() != l.v.cols())
      throw Error("KV block: layer " + std::to_string(l.layer) + " has K and V of different shapes");
    if (info.heads <= 0 || l.k.cols() % info.heads != 0)
      throw Error("KV block: layer " + std::to_string(l.layer) + " width " + std::to_string(l.k.cols()) +
                  " is not a multiple of " + std::to_string(info.heads) + " heads");
    const std::size_t half = eb * static_cast<std::size_t>(l.k.size());
    std::vector<std::uint8_t> bytes(2 * half);
    put(l.k, info.dtype, bytes.data());
    put(l.v, info.dtype, bytes.data() + half);
    const std::uint32_t chunks = static_cast<std::uint32_t>(std::max<std::size_t>(1, (bytes.size() + chunk_bytes - 1) / chunk_bytes));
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
      b.total_bytes(bytes.size());
      const std::size_t from = static_cast<std::size_t>(c) * chunk_bytes;
      const std::size_t to = std::min(bytes.size(), from + chunk_bytes);
      b.chunk_offset(from);
      b.payload(std::vector<std::uint8_t>(bytes.begin() + static_cast<std::ptrdiff_t>(from), bytes.begin() + static_cast<std::ptrdiff_t>(to)));
      out.push_back(std::move(b));
    }
  }
  return out;
}

void KvAssembler::add(const uniwm::msg::KvBlock& b) {
  {
    std::lock_guard lock(mutex_);
    Pending& p = pending_[b.request_id()];
    if (p.order == 0) p.order = ++counter_;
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
    } else if (b.chunk_offset() + b.payload().size() > b.total_bytes()) {
      fail("chunk payload runs past total_bytes");
    } else if (b.block_index() >= b.block_count()) {
      fail("block_index beyond block_count");
    } else {
      Block& blk = p.blocks[b.block_index()];
      if (blk.have.empty()) {
        blk.first = b;
        blk.first.payload().clear();
        blk.bytes.assign(b.total_bytes(), 0);
        blk.have.assign(b.chunks(), false);
      }
      const auto& f = blk.first;
      if (f.total_bytes() != b.total_bytes() || f.chunks() != b.chunks() || f.layer() != b.layer() || f.tokens() != b.tokens() ||
          f.heads() != b.heads() || f.head_dim() != b.head_dim() || f.dtype() != b.dtype() || f.block_count() != b.block_count()) {
        fail("chunks disagree on the block's shape");
      } else if (!blk.have[b.chunk()]) {
        std::copy(b.payload().begin(), b.payload().end(), blk.bytes.begin() + static_cast<std::ptrdiff_t>(b.chunk_offset()));
        blk.have[b.chunk()] = true;
        ++blk.received;
      }
    }
    // Bounded memory: requests nobody takes (a client that died) are dropped oldest first.
    while (pending_.size() > max_pending_) {
      auto oldest = std::min_element(pending_.begin(), pending_.end(),
                                     [](const auto& a, const auto& c) { return a.second.order < c.second.order; });
      pending_.erase(oldest);
    }
  }
  cv_.notify_all();
}

bool KvAssembler::complete(const Pending& p, std::uint32_t count) {
  if (!p.error.empty()) return true;
  if (p.blocks.size() != count) return false;
  for (const auto& [i, b] : p.blocks)
    if (b.received != b.have.size()) return false;
  return true;
}

std::vector<LayerKv> KvAssembler::take(std::uint64_t id, std::uint32_t count, std::chrono::milliseconds timeout) {
  if (count == 0) return {};
  std::unique_lock lock(mutex_);
  const bool done = cv_.wait_for(lock, timeout, [&] {
    auto it = pending_.find(id);
    return it != pending_.end() && complete(it->second, count);
  });
  if (!done) {
    pending_.erase(id);
    throw Error("KV blocks of request " + std::to_string(id) + ": not all " + std::to_string(count) + " arrived in time");
  }
  Pending p = std::move(pending_.at(id));
  pending_.erase(id);
  lock.unlock();
  if (!p.error.empty()) throw Error(p.error);
  std::vector<LayerKv> out;
  for (auto& [i, b] : p.blocks) {
    const auto& f = b.first;
    LayerKv l;
    l.layer = f.layer();
    const int width = f.heads() * f.head_dim();
    l.k.resize(f.tokens(), width);
    l.v.resize(f.tokens(), width);
    const std::size_t half = b.bytes.size() / 2;
    get(l.k, f.dtype(), b.bytes.data());
    get(l.v, f.dtype(), b.bytes.data() + half);
    if (!l.k.allFinite() || !l.v.allFinite())
      throw Error("KV block " + std::to_string(i) + " (layer " + std::to_string(l.layer) + ") of request " + std::to_string(id) +
                  ": holds NaN or Inf");
    out.push_back(std::move(l));
  }
  return out;
}

void KvAssembler::forget(std::uint64_t id) {
  std::lock_guard lock(mutex_);
  pending_.erase(id);
}

}  // namespace uniwm::components
