#pragma once
#include <cstdint>
// Per-layer keys and values of the tokens seen so far, exactly as attention uses them
// (after q/k norm and RoPE). Prefill and decode append; truncate rewinds to reuse a prefix.
#include <vector>

#include "worldmodel/model_config.h"
#include "worldmodel/parameters.h"

namespace uniwm::worldmodel {

class KvCache {
 public:
  KvCache(const ModelConfig& config, int capacity);

  int length() const { return length_; }
  int capacity() const { return capacity_; }
  void truncate(int position);  // keeps positions [0, position)
  // Room for `capacity` positions, the ones held kept (a reused prefix grows into a longer prompt).
  void ensure_capacity(int capacity);
  // Keeps positions [0, positions) and frees the room past them (capacity: positions, at least 1).
  void shrink_to(int positions);
  void clear() { length_ = 0; }

  // Keys without q/k norm (after RoPE), kept only for the layers where the published code's
  // compatibility setting needs them (AttentionMemory::published_quirks); allocated on first use.
  RowMatrix& raw_keys(int layer);
  const RowMatrix& raw_keys(int layer) const;
  RowMatrix& keys(int layer) { return k_.at(layer); }
  RowMatrix& values(int layer) { return v_.at(layer); }
  const RowMatrix& keys(int layer) const { return k_.at(layer); }
  const RowMatrix& values(int layer) const { return v_.at(layer); }
  void set_length(int length);  // used by the transformer after appending

 private:
  int capacity_;
  int length_ = 0;
  int kv_dim_;
  std::vector<RowMatrix> k_, v_, raw_k_;
};

// K and V rows of one layer: a span of tokens, or a memory bank supplied to attention.
struct LayerKv {
  int layer = 0;
  RowMatrix k;  // [tokens, kv_dim]
  RowMatrix v;
};

// Extra keys/values that queries at chosen layers also attend to (the paper's fused memory,
// Eq. 8-11). By default every query sees them; a query span [query_begin, query_end) of
// absolute positions restricts that (how the published code applied it).
struct AttentionMemory {
  std::vector<LayerKv> layers;
  int query_begin = 0;
  int query_end = 1 << 30;
  // The published code's use: the span's queries are replaced by their attention over the
  // memory alone (no mask), then attend normally (without the memory).
  bool replace_queries = false;
  // Compatibility with memory_bank.py's literal arithmetic at the memory's layers (only with
  // replace_queries): queries and memory keys without q/k norm; the prompt's queries attend to
  // the normed keys (SDPA's top-left causal mask over the cache holding both copies), and a
  // decoded token to both the normed and the un-normed key of every position (K/V appended
  // twice). Needs a prefill from position 0, then one token per forward, as HF generate does.
  bool published_quirks = false;
  const LayerKv* find(int layer) const {
    for (const auto& l : layers)
      if (l.layer == layer) return &l;
    return nullptr;
  }
};

}  // namespace uniwm::worldmodel
