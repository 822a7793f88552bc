#include "worldmodel/backprop.h"

#include <optional>
#include <vector>

#include "worldmodel/block.h"
#include "worldmodel/error.h"
#include "worldmodel/transformer.h"

namespace uniwm::worldmodel {
namespace {

// The gradient buffers of one pass, resolved once: model tensors (full training) and LoRA
// factors (adapter training); norm gradients go to scratch when the model's are not wanted.
struct PassGradients {
  std::optional<ModelGradients> model;
  struct LoraFactors {
    MatrixMap a, b;
  };
  std::vector<std::array<std::optional<LoraFactors>, 4>> lora;
  std::vector<float> scratch;

  PassGradients(const ModelConfig& c, const LoraAdapters* adapters, Gradients g) {
    if (g.model) model.emplace(*g.model, c.num_hidden_layers);
    if (!adapters || !g.lora) return;
    lora.resize(static_cast<std::size_t>(c.num_hidden_layers));
    for (int l = 0; l < c.num_hidden_layers; ++l)
      for (int p = 0; p < 4; ++p)
        if (adapters->adapts(l, kProjectionNames[p]))
          lora[l][p].emplace(LoraFactors{g.lora->matrix(LoraAdapters::a_name(l, kProjectionNames[p])),
                                         g.lora->matrix(LoraAdapters::b_name(l, kProjectionNames[p]))});
  }
  // A norm's gradient buffer: the model's, or zeroed scratch of the same size.
  std::span<float> norm(std::span<float> (*pick)(LayerGradients&), int layer, std::size_t size) {
    if (model) return pick(model->layers[layer]);
    scratch.assign(size, 0.0f);
    return scratch;
  }
};

// dx += dy W, dW += dy^T x when model gradients are kept.
void linear_grad(const RowMatrix& dy, const RowMatrix& x, const WeightMatrix& w, MatrixMap* dw, RowMatrix& dx) {
  linear_backward(dy, x, w, &dx, dw);
}

// Backward of y = x W^T + s (x A^T) B^T for projection p of layer l.
void project_backward(const LayerWeights& w, LayerGradients* gw, const LoraLayer* lora, float scale, PassGradients& g, int l, int p,
                      const RowMatrix& dy, const RowMatrix& x, const RowMatrix& ua, RowMatrix& dx) {
  linear_grad(dy, x, w.attn[p], gw ? &gw->attn[p] : nullptr, dx);
  if (!lora || !lora->projection[p]) return;
  const auto& f = *lora->projection[p];
  const RowMatrix dua = scale * (dy * f.b);
  dx.noalias() += dua * f.a;
  if (!g.lora.empty() && g.lora[l][p]) {
    g.lora[l][p]->b.noalias() += scale * (dy.transpose() * ua);
    g.lora[l][p]->a.noalias() += dua.transpose() * x;
  }
}

// d(sublayer output) from d(residual sum): a swin block added RMSNorm(output), a pre-norm one
// the output itself.
RowMatrix sublayer_output_grad(const ModelConfig& c, const RowMatrix& dy, const RowMatrix& out, std::span<const float> w,
                               const Vector& rstd, std::span<float> dw) {
  if (!c.swin_norm) return dy;
  RowMatrix d = RowMatrix::Zero(dy.rows(), dy.cols());
  rmsnorm_backward(dy, out, w, rstd, d, dw);
  return d;
}

// The SwiGLU MLP's backward: adds d(mlp input) into dmlp_in.
void mlp_backward(const ModelConfig& c, const LayerWeights& w, LayerGradients* gw, const BlockActivations& a, const RowMatrix& mlp_in,
                  const RowMatrix& dmlp, RowMatrix& dmlp_in) {
  const auto T = dmlp.rows();
  RowMatrix dact = RowMatrix::Zero(T, c.intermediate_size);
  linear_grad(dmlp, a.act, w.down_proj, gw ? &gw->down_proj : nullptr, dact);
  RowMatrix dgate = RowMatrix::Zero(T, c.intermediate_size), dup = RowMatrix::Zero(T, c.intermediate_size);
  swiglu_backward(dact, a.gate, a.up, dgate, dup);
  linear_grad(dgate, mlp_in, w.gate_proj, gw ? &gw->gate_proj : nullptr, dmlp_in);
  linear_grad(dup, mlp_in, w.up_proj, gw ? &gw->up_proj : nullptr, dmlp_in);
}

// Backward of one block: dx holds d(block output) on entry and d(block input) on return.
void block_backward(const ModelConfig& c, const LayerWeights& w, const LoraLayer* lora, float scale, PassGradients& g, int l,
                    std::span<const int> positions, const BlockActivations& a, RowMatrix& dx) {
  const int T = static_cast<int>(dx.rows());
  const int heads = c.num_attention_heads, kv_heads = c.num_key_value_heads;
  LayerGradients* gw = g.model ? &g.model->layers[l] : nullptr;
  const RowMatrix& attn_in = c.swin_norm ? a.x : a.attn_in;
  const RowMatrix& mlp_in = c.swin_norm ? a.h : a.mlp_in;
  auto post_norm_grad = [&] {
    return g.norm([](LayerGradients& t) { return t.post_attention_norm; }, l, w.post_attention_norm.size());
  };
  auto input_norm_grad = [&] { return g.norm([](LayerGradients& t) { return t.input_norm; }, l, w.input_norm.size()); };
  RowMatrix dh = dx;
  const RowMatrix dmlp = c.swin_norm ? sublayer_output_grad(c, dx, a.mlp, w.post_attention_norm, a.rstd_swin_mlp, post_norm_grad()) : dx;
  RowMatrix dmlp_in = RowMatrix::Zero(T, c.hidden_size);
  mlp_backward(c, w, gw, a, mlp_in, dmlp, dmlp_in);
  if (c.swin_norm) {
    dh += dmlp_in;
  } else {
    rmsnorm_backward(dmlp_in, a.h, w.post_attention_norm, a.rstd_post, dh, post_norm_grad());
  }
  // dh holds d(h); h = x + o (pre-norm) or x + norm(o) (swin).
  const RowMatrix d_o = c.swin_norm ? sublayer_output_grad(c, dh, a.o, w.input_norm, a.rstd_swin_o, input_norm_grad()) : dh;
  RowMatrix datt = RowMatrix::Zero(T, c.hidden_size);
  project_backward(w, gw, lora, scale, g, l, kOProj, d_o, a.att, a.ua[kOProj], datt);
  RowMatrix dqn = RowMatrix::Zero(T, c.hidden_size), dkn = RowMatrix::Zero(T, c.kv_dim()), dv = RowMatrix::Zero(T, c.kv_dim());
  attention_backward(datt, a.qn, a.kn, a.qkv[kVProj], heads, kv_heads, a.probs, dqn, dkn, dv);
  rope_apply(dqn, heads, positions, c.rope_theta, true);
  rope_apply(dkn, kv_heads, positions, c.rope_theta, true);
  RowMatrix dq = RowMatrix::Zero(T, c.hidden_size), dk = RowMatrix::Zero(T, c.kv_dim());
  // q/k norm backward; without model gradients (LoRA) the affine's gradients go to scratch.
  auto norm_backward = [&](std::span<const float> weight, std::span<float> LayerGradients::*gw_weight,
                           std::span<float> LayerGradients::*gw_bias, const RowMatrix& dy, const RowMatrix& hat,
                           const RowMatrix& rstd, int norm_heads, RowMatrix& din) {
    std::vector<float> sw, sb;
    std::span<float> dw = gw ? gw->*gw_weight : (sw.assign(weight.size(), 0), std::span<float>(sw));
    std::span<float> db = gw ? gw->*gw_bias : (sb.assign(weight.size(), 0), std::span<float>(sb));
    headnorm_backward(dy, hat, rstd, norm_heads, weight, din, dw, db);
  };
  norm_backward(w.q_norm_weight, &LayerGradients::q_norm_weight, &LayerGradients::q_norm_bias, dqn, a.q_hat, a.q_rstd, heads, dq);
  norm_backward(w.k_norm_weight, &LayerGradients::k_norm_weight, &LayerGradients::k_norm_bias, dkn, a.k_hat, a.k_rstd, kv_heads, dk);
  RowMatrix dattn_in = RowMatrix::Zero(T, c.hidden_size);
  project_backward(w, gw, lora, scale, g, l, kQProj, dq, attn_in, a.ua[kQProj], dattn_in);
  project_backward(w, gw, lora, scale, g, l, kKProj, dk, attn_in, a.ua[kKProj], dattn_in);
  project_backward(w, gw, lora, scale, g, l, kVProj, dv, attn_in, a.ua[kVProj], dattn_in);
  dx = dh;
  if (c.swin_norm) {
    dx += dattn_in;
  } else {
    rmsnorm_backward(dattn_in, a.x, w.input_norm, a.rstd_in, dx, input_norm_grad());
  }
}

}  // namespace

LossValues forward_backward(const Model& model, const LoraAdapters* lora, std::span<const int> tokens, const LossSpec& spec,
                            Gradients grads) {
  return forward_backward(Transformer(model), lora, tokens, spec, grads);
}

LossValues forward_backward(const Transformer& transformer, const LoraAdapters* lora, std::span<const int> tokens,
                            const LossSpec& spec, Gradients grads) {
  const ModelConfig& c = transformer.config();
  const ModelWeights& w = transformer.weights();
  const std::optional<LoraWeights> lw = lora ? std::optional<LoraWeights>(std::in_place, *lora, c.num_hidden_layers) : std::nullopt;
  const bool backward = grads.model || grads.lora || grads.lm_head;
  Transformer::TrainingActivations acts;
  const RowMatrix logits = transformer.forward_sequence(tokens, lw ? &*lw : nullptr, backward ? &acts : nullptr);
  const int T = static_cast<int>(tokens.size());
  RowMatrix dlogits;
  if (backward) dlogits = RowMatrix::Zero(T, c.vocab_size);
  LossValues values = compute_losses(logits, spec, backward ? &dlogits : nullptr);
  if (!backward) return values;

  PassGradients g(c, lora, grads);
  RowMatrix dnormed = RowMatrix::Zero(T, c.hidden_size);
  linear_grad(dlogits, acts.final_normed, w.lm_head, g.model ? &g.model->lm_head : grads.lm_head, dnormed);
  RowMatrix dx = RowMatrix::Zero(T, c.hidden_size);
  std::vector<float> scratch(g.model ? 0 : w.final_norm.size(), 0.0f);
  rmsnorm_backward(dnormed, acts.final_in, w.final_norm, acts.final_rstd, dx, g.model ? g.model->final_norm : std::span<float>(scratch));
  std::vector<int> positions(T);
  for (int t = 0; t < T; ++t) positions[t] = t;
  for (int l = c.num_hidden_layers - 1; l >= 0; --l)
    block_backward(c, w.layers[l], lw ? &lw->layers[l] : nullptr, lw ? lw->scale : 0.0f, g, l, positions, acts.layers[l], dx);
  if (g.model)
    for (int t = 0; t < T; ++t) g.model->embed.row(tokens[t]) += dx.row(t);
  return values;
}

}  // namespace uniwm::worldmodel
