#include "worldmodel/kv_cache.h"

#include <algorithm>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

KvCache::KvCache(const ModelConfig& config, int capacity) : capacity_(capacity), kv_dim_(config.kv_dim()) {
  if (capacity <= 0) throw Error("KV cache capacity must be positive");
  for (int l = 0; l < config.num_hidden_layers; ++l) {
    k_.emplace_back(capacity, config.kv_dim());
    v_.emplace_back(capacity, config.kv_dim());
  }
  raw_k_.resize(k_.size());
}

RowMatrix& KvCache::raw_keys(int layer) {
  RowMatrix& k = raw_k_.at(layer);
  if (k.rows() == 0) k.resize(capacity_, kv_dim_);
  return k;
}

const RowMatrix& KvCache::raw_keys(int layer) const {
  const RowMatrix& k = raw_k_.at(layer);
  if (k.rows() == 0) throw Error("KV cache: layer " + std::to_string(layer) + " holds no un-normed keys (not a published-code memory layer)");
  return k;
}

void KvCache::truncate(int position) {
  if (position < 0 || position > length_)
    throw Error("KV cache: cannot truncate to " + std::to_string(position) + ", length is " + std::to_string(length_));
  length_ = position;
}

void KvCache::ensure_capacity(int capacity) {
  if (capacity <= capacity_) return;
  for (auto* layers : {&k_, &v_, &raw_k_})
    for (RowMatrix& m : *layers)
      if (m.rows() > 0) m.conservativeResize(capacity, kv_dim_);
  capacity_ = capacity;
}

void KvCache::shrink_to(int positions) {
  if (positions < 0) throw Error("KV cache: cannot shrink to " + std::to_string(positions) + " positions");
  const int capacity = std::max(positions, 1);
  if (capacity >= capacity_) return;
  // Matrix by matrix, so that the copy needs one layer's room at a time.
  for (auto* layers : {&k_, &v_, &raw_k_})
    for (RowMatrix& m : *layers)
      if (m.rows() > 0) m.conservativeResize(capacity, kv_dim_);
  capacity_ = capacity;
  length_ = std::min(length_, positions);
}

void KvCache::set_length(int length) {
  if (length < 0 || length > capacity_) throw Error("KV cache: length beyond capacity");
  length_ = length;
}

}  // namespace uniwm::worldmodel
