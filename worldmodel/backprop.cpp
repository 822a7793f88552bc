#include "worldmodel/backprop.h"

#include <vector>

#include "worldmodel/error.h"
#include "worldmodel/layers.h"

namespace uniwm::worldmodel {
namespace {

struct LayerActivations {
  RowMatrix x;        // block input
  RowMatrix attn_in;  // RMSNorm(x) (pre-norm) or x (swin)
  Vector rstd_in;
  RowMatrix q, k, v;             // projections
  RowMatrix qn, kn;              // after q/k norm and RoPE (what attention sees)
  RowMatrix q_hat, k_hat;        // normalised, before the affine
  RowMatrix q_rstd, k_rstd;
  std::vector<RowMatrix> probs;  // attention probabilities per head
  RowMatrix att;                 // attention output, o_proj input
  RowMatrix o;
  RowMatrix h;                   // after the attention residual
  RowMatrix mlp_in;              // RMSNorm(h) (pre-norm) or h (swin)
  Vector rstd_post;
  RowMatrix gate, up, act, mlp;
  Vector rstd_swin_o, rstd_swin_mlp;  // swin: norms of o and of the MLP output
  RowMatrix ua[4];                    // LoRA: x A^T per adapted projection (q, k, v, o)
};

const char* const kProjections[4] = {"self_attn.q_proj", "self_attn.k_proj", "self_attn.v_proj", "self_attn.o_proj"};

// y = x W^T + s (x A^T) B^T for projection p of layer l.
void project(const Model& m, const LoraAdapters* lora, int l, int p, const RowMatrix& x, RowMatrix& y, RowMatrix& ua) {
  linear_forward(x, m.weights().matrix(layer_tensor(l, std::string(kProjections[p]) + ".weight")), y);
  if (lora && lora->adapts(l, kProjections[p])) {
    ua.noalias() = x * lora->params().matrix(LoraAdapters::a_name(l, kProjections[p])).transpose();
    y.noalias() += lora->scale() * (ua * lora->params().matrix(LoraAdapters::b_name(l, kProjections[p])).transpose());
  }
}

void project_backward(const Model& m, const LoraAdapters* lora, Gradients& g, int l, int p, const RowMatrix& dy,
                      const RowMatrix& x, const RowMatrix& ua, RowMatrix& dx) {
  const std::string wname = layer_tensor(l, std::string(kProjections[p]) + ".weight");
  const auto w = m.weights().matrix(wname);
  if (g.model) {
    auto dw = g.model->matrix(wname);
    linear_backward(dy, x, w, &dx, &dw);
  } else {
    linear_backward(dy, x, w, &dx, nullptr);
  }
  if (lora && lora->adapts(l, kProjections[p])) {
    const auto a = lora->params().matrix(LoraAdapters::a_name(l, kProjections[p]));
    const auto b = lora->params().matrix(LoraAdapters::b_name(l, kProjections[p]));
    const RowMatrix dua = lora->scale() * (dy * b);
    dx.noalias() += dua * a;
    if (g.lora) {
      g.lora->matrix(LoraAdapters::b_name(l, kProjections[p])).noalias() += lora->scale() * (dy.transpose() * ua);
      g.lora->matrix(LoraAdapters::a_name(l, kProjections[p])).noalias() += dua.transpose() * x;
    }
  }
}

}  // namespace

LossValues forward_backward(const Model& model, const LoraAdapters* lora, std::span<const int> tokens,
                            const LossSpec& spec, Gradients grads) {
  const ModelConfig& c = model.config();
  const ParameterSet& w = model.weights();
  const int T = static_cast<int>(tokens.size());
  if (T == 0) throw Error("training: empty sequence");
  if (T > c.max_position_embeddings)
    throw Error("training: sequence of " + std::to_string(T) + " tokens exceeds max_position_embeddings " +
                std::to_string(c.max_position_embeddings));
  for (int t = 0; t < T; ++t)
    if (tokens[t] < 0 || tokens[t] >= c.vocab_size)
      throw Error("training: token id " + std::to_string(tokens[t]) + " at position " + std::to_string(t) +
                  " is outside the vocabulary of " + std::to_string(c.vocab_size));
  const float eps = static_cast<float>(c.rms_norm_eps);
  const int heads = c.num_attention_heads, kv_heads = c.num_key_value_heads;
  std::vector<int> positions(T);
  for (int t = 0; t < T; ++t) positions[t] = t;

  // ---- forward ----
  std::vector<LayerActivations> acts(c.num_hidden_layers);
  RowMatrix x(T, c.hidden_size);
  const auto embed = w.matrix("model.embed_tokens.weight");
  for (int t = 0; t < T; ++t) x.row(t) = embed.row(tokens[t]);
  for (int l = 0; l < c.num_hidden_layers; ++l) {
    auto& a = acts[l];
    auto name = [l](const char* s) { return layer_tensor(l, s); };
    a.x = x;
    if (c.swin_norm) a.attn_in = x;
    else rmsnorm_forward(x, w.tensor(name("input_layernorm.weight")), eps, a.attn_in, a.rstd_in);
    project(model, lora, l, 0, a.attn_in, a.q, a.ua[0]);
    project(model, lora, l, 1, a.attn_in, a.k, a.ua[1]);
    project(model, lora, l, 2, a.attn_in, a.v, a.ua[2]);
    headnorm_forward(a.q, heads, w.tensor(name("self_attn.q_norm.weight")), w.tensor(name("self_attn.q_norm.bias")), 1e-5f,
                     a.qn, a.q_hat, a.q_rstd);
    headnorm_forward(a.k, kv_heads, w.tensor(name("self_attn.k_norm.weight")), w.tensor(name("self_attn.k_norm.bias")), 1e-5f,
                     a.kn, a.k_hat, a.k_rstd);
    rope_apply(a.qn, heads, positions, c.rope_theta);
    rope_apply(a.kn, kv_heads, positions, c.rope_theta);
    attention_forward(a.qn, a.kn, a.v, heads, kv_heads, a.att, a.probs);
    project(model, lora, l, 3, a.att, a.o, a.ua[3]);
    if (c.swin_norm) {
      RowMatrix on;
      rmsnorm_forward(a.o, w.tensor(name("input_layernorm.weight")), eps, on, a.rstd_swin_o);
      a.h = x + on;
      a.mlp_in = a.h;
    } else {
      a.h = x + a.o;
      rmsnorm_forward(a.h, w.tensor(name("post_attention_layernorm.weight")), eps, a.mlp_in, a.rstd_post);
    }
    linear_forward(a.mlp_in, w.matrix(name("mlp.gate_proj.weight")), a.gate);
    linear_forward(a.mlp_in, w.matrix(name("mlp.up_proj.weight")), a.up);
    swiglu_forward(a.gate, a.up, a.act);
    linear_forward(a.act, w.matrix(name("mlp.down_proj.weight")), a.mlp);
    if (c.swin_norm) {
      RowMatrix mn;
      rmsnorm_forward(a.mlp, w.tensor(name("post_attention_layernorm.weight")), eps, mn, a.rstd_swin_mlp);
      x = a.h + mn;
    } else {
      x = a.h + a.mlp;
    }
  }
  RowMatrix final_normed, logits;
  Vector final_rstd;
  rmsnorm_forward(x, w.tensor("model.norm.weight"), eps, final_normed, final_rstd);
  linear_forward(final_normed, w.matrix("lm_head.weight"), logits);

  const bool backward = grads.model || grads.lora;
  RowMatrix dlogits;
  if (backward) dlogits = RowMatrix::Zero(T, c.vocab_size);
  LossValues values = compute_losses(logits, spec, backward ? &dlogits : nullptr);
  if (!backward) return values;

  // ---- backward ----
  RowMatrix dnormed = RowMatrix::Zero(T, c.hidden_size);
  if (grads.model) {
    auto dw = grads.model->matrix("lm_head.weight");
    linear_backward(dlogits, final_normed, w.matrix("lm_head.weight"), &dnormed, &dw);
  } else {
    linear_backward(dlogits, final_normed, w.matrix("lm_head.weight"), &dnormed, nullptr);
  }
  RowMatrix dx = RowMatrix::Zero(T, c.hidden_size);
  std::vector<float> scratch;
  auto dw_or_scratch = [&](const std::string& n, std::size_t size) -> std::span<float> {
    if (grads.model) return grads.model->tensor(n);
    scratch.assign(size, 0.0f);
    return scratch;
  };
  rmsnorm_backward(dnormed, x, w.tensor("model.norm.weight"), final_rstd, dx,
                   dw_or_scratch("model.norm.weight", c.hidden_size));

  for (int l = c.num_hidden_layers - 1; l >= 0; --l) {
    auto& a = acts[l];
    auto name = [l](const char* s) { return layer_tensor(l, s); };
    auto mat_grad = [&](const char* s, const RowMatrix& dy, const RowMatrix& in, RowMatrix& din) {
      const auto wm = w.matrix(name(s));
      if (grads.model) {
        auto dwm = grads.model->matrix(name(s));
        linear_backward(dy, in, wm, &din, &dwm);
      } else {
        linear_backward(dy, in, wm, &din, nullptr);
      }
    };
    // dx holds d(block output).
    RowMatrix dh = dx;
    RowMatrix dmlp;
    if (c.swin_norm) {
      dmlp = RowMatrix::Zero(T, c.hidden_size);
      rmsnorm_backward(dx, a.mlp, w.tensor(name("post_attention_layernorm.weight")), a.rstd_swin_mlp, dmlp,
                       dw_or_scratch(name("post_attention_layernorm.weight"), c.hidden_size));
    } else {
      dmlp = dx;
    }
    RowMatrix dact = RowMatrix::Zero(T, c.intermediate_size);
    mat_grad("mlp.down_proj.weight", dmlp, a.act, dact);
    RowMatrix dgate = RowMatrix::Zero(T, c.intermediate_size), dup = RowMatrix::Zero(T, c.intermediate_size);
    swiglu_backward(dact, a.gate, a.up, dgate, dup);
    RowMatrix dmlp_in = RowMatrix::Zero(T, c.hidden_size);
    mat_grad("mlp.gate_proj.weight", dgate, a.mlp_in, dmlp_in);
    mat_grad("mlp.up_proj.weight", dup, a.mlp_in, dmlp_in);
    if (c.swin_norm) {
      dh += dmlp_in;
    } else {
      rmsnorm_backward(dmlp_in, a.h, w.tensor(name("post_attention_layernorm.weight")), a.rstd_post, dh,
                       dw_or_scratch(name("post_attention_layernorm.weight"), c.hidden_size));
    }
    // dh holds d(h); h = x + o (pre-norm) or x + norm(o) (swin).
    RowMatrix d_o;
    if (c.swin_norm) {
      d_o = RowMatrix::Zero(T, c.hidden_size);
      rmsnorm_backward(dh, a.o, w.tensor(name("input_layernorm.weight")), a.rstd_swin_o, d_o,
                       dw_or_scratch(name("input_layernorm.weight"), c.hidden_size));
    } else {
      d_o = dh;
    }
    RowMatrix datt = RowMatrix::Zero(T, c.hidden_size);
    project_backward(model, lora, grads, l, 3, d_o, a.att, a.ua[3], datt);
    RowMatrix dqn = RowMatrix::Zero(T, c.hidden_size), dkn = RowMatrix::Zero(T, c.kv_dim()), dv = RowMatrix::Zero(T, c.kv_dim());
    attention_backward(datt, a.qn, a.kn, a.v, heads, kv_heads, a.probs, dqn, dkn, dv);
    rope_apply(dqn, heads, positions, c.rope_theta, true);
    rope_apply(dkn, kv_heads, positions, c.rope_theta, true);
    RowMatrix dq = RowMatrix::Zero(T, c.hidden_size), dk = RowMatrix::Zero(T, c.kv_dim());
    // q/k norm backward; without model gradients (LoRA) the affine's gradients go to scratch.
    auto norm_backward = [&](const char* weight, const char* bias, const RowMatrix& dy, const RowMatrix& hat,
                             const RowMatrix& rstd, int norm_heads, RowMatrix& din) {
      const std::size_t size = w.tensor(name(weight)).size();
      std::vector<float> sw, sb;
      std::span<float> gw = grads.model ? grads.model->tensor(name(weight)) : (sw.assign(size, 0), std::span<float>(sw));
      std::span<float> gb = grads.model ? grads.model->tensor(name(bias)) : (sb.assign(size, 0), std::span<float>(sb));
      headnorm_backward(dy, hat, rstd, norm_heads, w.tensor(name(weight)), din, gw, gb);
    };
    norm_backward("self_attn.q_norm.weight", "self_attn.q_norm.bias", dqn, a.q_hat, a.q_rstd, heads, dq);
    norm_backward("self_attn.k_norm.weight", "self_attn.k_norm.bias", dkn, a.k_hat, a.k_rstd, kv_heads, dk);
    RowMatrix dattn_in = RowMatrix::Zero(T, c.hidden_size);
    project_backward(model, lora, grads, l, 0, dq, a.attn_in, a.ua[0], dattn_in);
    project_backward(model, lora, grads, l, 1, dk, a.attn_in, a.ua[1], dattn_in);
    project_backward(model, lora, grads, l, 2, dv, a.attn_in, a.ua[2], dattn_in);
    dx = dh;
    if (c.swin_norm) {
      dx += dattn_in;
    } else {
      rmsnorm_backward(dattn_in, a.x, w.tensor(name("input_layernorm.weight")), a.rstd_in, dx,
                       dw_or_scratch(name("input_layernorm.weight"), c.hidden_size));
    }
  }
  if (grads.model) {
    auto de = grads.model->matrix("model.embed_tokens.weight");
    for (int t = 0; t < T; ++t) de.row(tokens[t]) += dx.row(t);
  }
  return values;
}

}  // namespace uniwm::worldmodel
