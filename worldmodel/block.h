#pragma once
// The Chameleon block, written once: the weights of every layer resolved from their Hugging
// Face names when an engine is built (never looked up per call), and one block forward that
// inference (KV cache, memory) and training (keeping activations for backward) both run. The
// BF16 and int8 paths port this one function.
#include <array>
#include <functional>
#include <optional>
#include <span>
#include <vector>

#include "worldmodel/layers.h"
#include "worldmodel/lora.h"
#include "worldmodel/model.h"

namespace uniwm::worldmodel {

// The attention projections, in the order LoRA adapters and activations index them.
enum Projection { kQProj = 0, kKProj, kVProj, kOProj };
inline constexpr const char* kProjectionNames[4] = {"self_attn.q_proj", "self_attn.k_proj", "self_attn.v_proj", "self_attn.o_proj"};

// One layer's tensors: a model's weights (matrices in their stored dtype) or, for training,
// the gradients in a parameter set of the model's layout.
template <class Set, class Matrix, class Span>
struct LayerTensors {
  LayerTensors(Set& set, int layer);
  std::array<Matrix, 4> attn;  // q, k, v, o projections [out, in]
  Matrix gate_proj, up_proj, down_proj;
  Span input_norm, post_attention_norm;
  Span q_norm_weight, q_norm_bias, k_norm_weight, k_norm_bias;
};
template <class Set, class Matrix, class Span>
struct ModelTensors {
  ModelTensors(Set& set, int layers);
  Matrix embed, lm_head;
  Span final_norm;
  std::vector<LayerTensors<Set, Matrix, Span>> layers;
};
using LayerWeights = LayerTensors<const Model, WeightMatrix, std::span<const float>>;
using LayerGradients = LayerTensors<ParameterSet, MatrixMap, std::span<float>>;
struct ModelWeights : ModelTensors<const Model, WeightMatrix, std::span<const float>> {
  explicit ModelWeights(const Model& model) : ModelTensors(model, model.config().num_hidden_layers) {}
};
using ModelGradients = ModelTensors<ParameterSet, MatrixMap, std::span<float>>;

// A layer's LoRA factors per projection (none where it is not adapted).
struct LoraLayer {
  struct Factors {
    ConstMatrixMap a, b;  // A [r, in], B [out, r]
  };
  std::array<std::optional<Factors>, 4> projection;
};
struct LoraWeights {
  LoraWeights(const LoraAdapters& lora, int layers);
  float scale;
  std::vector<LoraLayer> layers;
};

// What a block computes on its way; training keeps one per layer for backward, inference
// reuses one as scratch.
struct BlockActivations {
  RowMatrix x;        // block input (kept for training only)
  RowMatrix attn_in;  // RMSNorm(x) (pre-norm); swin: unused (attention reads x)
  Vector rstd_in;
  std::array<RowMatrix, 3> qkv;  // projections q, k, v
  RowMatrix qn, kn;              // after q/k norm and RoPE (what attention sees)
  RowMatrix q_hat, k_hat;        // normalised, before the affine
  RowMatrix q_rstd, k_rstd;
  std::vector<RowMatrix> probs;  // attention probabilities per head (training)
  RowMatrix att;                 // attention output, o_proj input
  RowMatrix o;
  RowMatrix o_normed;            // swin: RMSNorm(o)
  RowMatrix h;                   // after the attention residual (kept for training only)
  RowMatrix mlp_in;              // RMSNorm(h) (pre-norm); swin: unused (the MLP reads h)
  Vector rstd_post;
  RowMatrix gate, up, act, mlp, mlp_normed;
  Vector rstd_swin_o, rstd_swin_mlp;  // swin: norms of o and of the MLP output
  std::array<RowMatrix, 4> ua;        // LoRA: x A^T per adapted projection
};

// Attention of a block: gets q and k after norm and RoPE and v; writes the attention output
// (and, for training, the probabilities). Inference puts k and v into its cache and attends to
// the cache and the memory; training attends within the sequence.
using BlockAttention = std::function<void(const RowMatrix& qn, const RowMatrix& kn, const RowMatrix& v, RowMatrix& out,
                                          std::vector<RowMatrix>* probs)>;

// x <- block(x) for tokens at `positions`. keep: fill every activation backward needs.
void block_forward(const ModelConfig& config, const LayerWeights& w, const LoraLayer* lora, float lora_scale,
                   std::span<const int> positions, const BlockAttention& attend, RowMatrix& x, BlockActivations& a, bool keep);

// y = x W^T (+ s (x A^T) B^T when adapted); ua keeps x A^T.
void project_forward(const RowMatrix& x, const WeightMatrix& w, const LoraLayer::Factors* lora, float scale, RowMatrix& y, RowMatrix& ua);

}  // namespace uniwm::worldmodel
