#include "worldmodel/block.h"

namespace uniwm::worldmodel {

namespace {
constexpr float kQkNormEps = 1e-5f;  // Chameleon's q/k LayerNorm
}

template <class Set, class Matrix, class Span>
LayerTensors<Set, Matrix, Span>::LayerTensors(Set& w, int l)
    : attn{w.matrix(layer_tensor(l, "self_attn.q_proj.weight")), w.matrix(layer_tensor(l, "self_attn.k_proj.weight")),
           w.matrix(layer_tensor(l, "self_attn.v_proj.weight")), w.matrix(layer_tensor(l, "self_attn.o_proj.weight"))},
      gate_proj(w.matrix(layer_tensor(l, "mlp.gate_proj.weight"))),
      up_proj(w.matrix(layer_tensor(l, "mlp.up_proj.weight"))),
      down_proj(w.matrix(layer_tensor(l, "mlp.down_proj.weight"))),
      input_norm(w.tensor(layer_tensor(l, "input_layernorm.weight"))),
      post_attention_norm(w.tensor(layer_tensor(l, "post_attention_layernorm.weight"))),
      q_norm_weight(w.tensor(layer_tensor(l, "self_attn.q_norm.weight"))),
      q_norm_bias(w.tensor(layer_tensor(l, "self_attn.q_norm.bias"))),
      k_norm_weight(w.tensor(layer_tensor(l, "self_attn.k_norm.weight"))),
      k_norm_bias(w.tensor(layer_tensor(l, "self_attn.k_norm.bias"))) {}

template <class Set, class Matrix, class Span>
ModelTensors<Set, Matrix, Span>::ModelTensors(Set& w, int count)
    : embed(w.matrix("model.embed_tokens.weight")), lm_head(w.matrix("lm_head.weight")), final_norm(w.tensor("model.norm.weight")) {
  layers.reserve(static_cast<std::size_t>(count));
  for (int l = 0; l < count; ++l) layers.emplace_back(w, l);
}

template struct LayerTensors<const Model, WeightMatrix, std::span<const float>>;
template struct LayerTensors<ParameterSet, MatrixMap, std::span<float>>;
template struct ModelTensors<const Model, WeightMatrix, std::span<const float>>;
template struct ModelTensors<ParameterSet, MatrixMap, std::span<float>>;

LoraWeights::LoraWeights(const LoraAdapters& lora, int count) : scale(lora.scale()), layers(static_cast<std::size_t>(count)) {
  for (int l = 0; l < count; ++l)
    for (int p = 0; p < 4; ++p)
      if (lora.adapts(l, kProjectionNames[p]))
        layers[l].projection[p].emplace(LoraLayer::Factors{lora.params().matrix(LoraAdapters::a_name(l, kProjectionNames[p])),
                                                           lora.params().matrix(LoraAdapters::b_name(l, kProjectionNames[p]))});
}

void project_forward(const RowMatrix& x, const WeightMatrix& w, const LoraLayer::Factors* lora, float scale, RowMatrix& y, RowMatrix& ua) {
  linear_forward(x, w, y);
  if (!lora) return;
  ua.noalias() = x * lora->a.transpose();
  y.noalias() += scale * (ua * lora->b.transpose());
}

void block_forward(const ModelConfig& c, const LayerWeights& w, const LoraLayer* lora, float lora_scale, std::span<const int> positions,
                   const BlockAttention& attend, RowMatrix& x, BlockActivations& a, bool keep) {
  const float eps = static_cast<float>(c.rms_norm_eps);
  const int heads = c.num_attention_heads, kv_heads = c.num_key_value_heads;
  auto factors = [&](int p) { return lora && lora->projection[p] ? &*lora->projection[p] : nullptr; };
  if (keep) a.x = x;
  // Pre-norm blocks normalise the input; swin blocks normalise the sublayers' outputs instead.
  const RowMatrix* attn_in = &x;
  if (!c.swin_norm) {
    rmsnorm_forward(x, w.input_norm, eps, a.attn_in, a.rstd_in);
    attn_in = &a.attn_in;
  }
  for (int p = kQProj; p <= kVProj; ++p) project_forward(*attn_in, w.attn[p], factors(p), lora_scale, a.qkv[p], a.ua[p]);
  headnorm_forward(a.qkv[kQProj], heads, w.q_norm_weight, w.q_norm_bias, kQkNormEps, a.qn, a.q_hat, a.q_rstd);
  headnorm_forward(a.qkv[kKProj], kv_heads, w.k_norm_weight, w.k_norm_bias, kQkNormEps, a.kn, a.k_hat, a.k_rstd);
  rope_apply(a.qn, heads, positions, c.rope_theta);
  rope_apply(a.kn, kv_heads, positions, c.rope_theta);
  attend(a.qn, a.kn, a.qkv[kVProj], a.att, keep ? &a.probs : nullptr);
  project_forward(a.att, w.attn[kOProj], factors(kOProj), lora_scale, a.o, a.ua[kOProj]);
  if (c.swin_norm) {
    rmsnorm_forward(a.o, w.input_norm, eps, a.o_normed, a.rstd_swin_o);
    x += a.o_normed;
  } else {
    x += a.o;
  }
  if (keep) a.h = x;
  const RowMatrix* mlp_in = &x;
  if (!c.swin_norm) {
    rmsnorm_forward(x, w.post_attention_norm, eps, a.mlp_in, a.rstd_post);
    mlp_in = &a.mlp_in;
  }
  linear_forward(*mlp_in, w.gate_proj, a.gate);
  linear_forward(*mlp_in, w.up_proj, a.up);
  swiglu_forward(a.gate, a.up, a.act);
  linear_forward(a.act, w.down_proj, a.mlp);
  if (c.swin_norm) {
    rmsnorm_forward(a.mlp, w.post_attention_norm, eps, a.mlp_normed, a.rstd_swin_mlp);
    x += a.mlp_normed;
  } else {
    x += a.mlp;
  }
}

}  // namespace uniwm::worldmodel
