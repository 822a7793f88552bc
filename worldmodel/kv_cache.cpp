#include "worldmodel/kv_cache.h"

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

KvCache::KvCache(const ModelConfig& config, int capacity) : capacity_(capacity) {
  if (capacity <= 0) throw Error("KV cache capacity must be positive");
  for (int l = 0; l < config.num_hidden_layers; ++l) {
    k_.emplace_back(capacity, config.kv_dim());
    v_.emplace_back(capacity, config.kv_dim());
  }
}

void KvCache::truncate(int position) {
  if (position < 0 || position > length_)
    throw Error("KV cache: cannot truncate to " + std::to_string(position) + ", length is " + std::to_string(length_));
  length_ = position;
}

void KvCache::set_length(int length) {
  if (length < 0 || length > capacity_) throw Error("KV cache: length beyond capacity");
  length_ = length;
}

}  // namespace uniwm::worldmodel
