#pragma once
// Inference with the Chameleon language model: the exact semantics of Hugging Face's
// ChameleonModel (pre-norm or swin-norm blocks, q/k LayerNorm per head, rotate-half RoPE,
// grouped-query attention, SwiGLU, untied lm_head), over a KV cache, with optional memory K/V
// that queries also attend to.
#include <optional>
#include <span>
#include <vector>

#include "worldmodel/block.h"
#include "worldmodel/kv_cache.h"
#include "worldmodel/model.h"

namespace uniwm::worldmodel {

// Sets the threads used by every kernel (OpenMP and Eigen). Results are bit-identical for a
// given thread count.
void set_num_threads(int threads);
int num_threads();

// The model's weights resolved once (block.h); the model must outlive it and keep its layout.
class Transformer {
 public:
  explicit Transformer(const Model& model) : model_(model), weights_(model) {}
  // With LoRA adapters applied unmerged at inference (y = x W^T + s (x A^T) B^T); the adapters
  // must outlive the transformer.
  Transformer(const Model& model, const LoraAdapters& lora)
      : model_(model), weights_(model), lora_(LoraWeights(lora, model.config().num_hidden_layers)) {}
  const ModelConfig& config() const { return model_.config(); }
  const Model& model() const { return model_; }
  const ModelWeights& weights() const { return weights_; }

  // Runs tokens at positions cache.length() ... and appends their K/V to the cache. Returns
  // logits [T, vocab], or only the last row when last_only.
  RowMatrix forward(std::span<const int> tokens, KvCache& cache, const AttentionMemory* memory = nullptr,
                    bool last_only = false) const;

  // The training pass's forward over one whole sequence from position 0: the same blocks,
  // attending within the sequence, adapted by `lora` when given; keeps every layer's
  // activations (and the final norm's input) in `acts` for backward when given. Returns the
  // logits [T, vocab], equal to forward()'s on the same tokens.
  struct TrainingActivations {
    std::vector<BlockActivations> layers;
    RowMatrix final_in, final_normed;
    Vector final_rstd;
  };
  RowMatrix forward_sequence(std::span<const int> tokens, const LoraWeights* lora = nullptr, TrainingActivations* acts = nullptr) const;

  // The K and V of positions [begin, end) at the given layers, as attention used them
  // (after q/k norm and RoPE): the paper's intra-step memory extraction (Eq. 7).
  // raw_keys: the keys without q/k norm instead (the published code's memory, see
  // AttentionMemory::published_quirks; the forward must have run with that setting).
  std::vector<LayerKv> span_kv(const KvCache& cache, std::span<const int> layers, int begin, int end, bool raw_keys = false) const;

  // Attention of queries q (positions first ..) over the cached keys/values of `layer` and,
  // when given, that layer's memory. Public so tests can check it against a direct computation.
  void attend(int layer, const RowMatrix& q, const KvCache& cache, int first, const AttentionMemory* memory,
              RowMatrix& out) const;
  // The same under AttentionMemory::published_quirks: q are the un-normed queries of `tokens`
  // positions from first; the cache holds this call's normed and un-normed keys already.
  void attend_published(int layer, const RowMatrix& q, const KvCache& cache, int first, int tokens, const AttentionMemory& memory,
                        RowMatrix& out) const;

 private:
  // Embeds tokens after checking them ("forward" or "training" names the caller in errors).
  RowMatrix embed(std::span<const int> tokens, int first, const char* who) const;

  const Model& model_;
  ModelWeights weights_;
  std::optional<LoraWeights> lora_;
};

}  // namespace uniwm::worldmodel
