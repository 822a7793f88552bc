#pragma once
// Inference with the Chameleon language model: the exact semantics of Hugging Face's
// ChameleonModel (pre-norm or swin-norm blocks, q/k LayerNorm per head, rotate-half RoPE,
// grouped-query attention, SwiGLU, untied lm_head), over a KV cache, with optional memory K/V
// that queries also attend to.
#include <span>
#include <vector>

#include "worldmodel/kv_cache.h"
#include "worldmodel/model.h"

namespace uniwm::worldmodel {

// Sets the threads used by every kernel (OpenMP and Eigen). Results are bit-identical for a
// given thread count.
void set_num_threads(int threads);
int num_threads();

class Transformer {
 public:
  explicit Transformer(const Model& model) : model_(model) {}
  const ModelConfig& config() const { return model_.config(); }
  const Model& model() const { return model_; }

  // Runs tokens at positions cache.length() ... and appends their K/V to the cache. Returns
  // logits [T, vocab], or only the last row when last_only.
  RowMatrix forward(std::span<const int> tokens, KvCache& cache, const AttentionMemory* memory = nullptr,
                    bool last_only = false) const;

  // The K and V of positions [begin, end) at the given layers, as attention used them
  // (after q/k norm and RoPE): the paper's intra-step memory extraction (Eq. 7).
  std::vector<LayerKv> span_kv(const KvCache& cache, std::span<const int> layers, int begin, int end) const;

  // Attention of queries q (positions first ..) over the cached keys/values of `layer` and,
  // when given, that layer's memory. Public so tests can check it against a direct computation.
  void attend(int layer, const RowMatrix& q, const KvCache& cache, int first, const AttentionMemory* memory,
              RowMatrix& out) const;

 private:
  const Model& model_;
};

}  // namespace uniwm::worldmodel
