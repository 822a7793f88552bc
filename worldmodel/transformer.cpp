#include "worldmodel/transformer.h"

#include <omp.h>

#include <cmath>
#include <limits>

#include "worldmodel/error.h"
#include "worldmodel/layers.h"

namespace uniwm::worldmodel {

void set_num_threads(int threads) {
  if (threads < 1) throw Error("thread count must be at least 1");
  omp_set_num_threads(threads);
  Eigen::setNbThreads(threads);
}

int num_threads() { return omp_get_max_threads(); }

RowMatrix Transformer::forward(std::span<const int> tokens, KvCache& cache, const AttentionMemory* memory,
                               bool last_only) const {
  const ModelConfig& c = config();
  const ParameterSet& w = model_.weights();
  const int T = static_cast<int>(tokens.size());
  const int first = cache.length();
  if (T == 0) throw Error("forward: no tokens");
  if (first + T > cache.capacity() || first + T > c.max_position_embeddings)
    throw Error("forward: sequence of " + std::to_string(first + T) + " tokens exceeds the context (cache " +
                std::to_string(cache.capacity()) + ", max_position_embeddings " + std::to_string(c.max_position_embeddings) + ")");
  for (int t = 0; t < T; ++t)
    if (tokens[t] < 0 || tokens[t] >= c.vocab_size)
      throw Error("forward: token id " + std::to_string(tokens[t]) + " at position " + std::to_string(first + t) +
                  " is outside the vocabulary of " + std::to_string(c.vocab_size));
  std::vector<int> positions(T);
  for (int t = 0; t < T; ++t) positions[t] = first + t;
  const float eps = static_cast<float>(c.rms_norm_eps);
  const int heads = c.num_attention_heads, kv_heads = c.num_key_value_heads;

  const auto embed = w.matrix("model.embed_tokens.weight");
  RowMatrix x(T, c.hidden_size);
  for (int t = 0; t < T; ++t) x.row(t) = embed.row(tokens[t]);

  RowMatrix normed, q, k, v, att, o, n_scratch, r_scratch, gate, up, act, mlp;
  Vector rstd;
  for (int l = 0; l < c.num_hidden_layers; ++l) {
    auto name = [l](const char* s) { return layer_tensor(l, s); };
    const RowMatrix* attn_in = &x;
    if (!c.swin_norm) {
      rmsnorm_forward(x, w.tensor(name("input_layernorm.weight")), eps, normed, rstd);
      attn_in = &normed;
    }
    linear_forward(*attn_in, w.matrix(name("self_attn.q_proj.weight")), q);
    linear_forward(*attn_in, w.matrix(name("self_attn.k_proj.weight")), k);
    linear_forward(*attn_in, w.matrix(name("self_attn.v_proj.weight")), v);
    RowMatrix qn, kn;
    headnorm_forward(q, heads, w.tensor(name("self_attn.q_norm.weight")), w.tensor(name("self_attn.q_norm.bias")), 1e-5f,
                     qn, n_scratch, r_scratch);
    headnorm_forward(k, kv_heads, w.tensor(name("self_attn.k_norm.weight")), w.tensor(name("self_attn.k_norm.bias")),
                     1e-5f, kn, n_scratch, r_scratch);
    rope_apply(qn, heads, positions, c.rope_theta);
    rope_apply(kn, kv_heads, positions, c.rope_theta);
    cache.keys(l).middleRows(first, T) = kn;
    cache.values(l).middleRows(first, T) = v;
    attend(l, qn, cache, first, memory, att);
    linear_forward(att, w.matrix(name("self_attn.o_proj.weight")), o);
    if (c.swin_norm) {
      rmsnorm_forward(o, w.tensor(name("input_layernorm.weight")), eps, normed, rstd);
      x += normed;
      linear_forward(x, w.matrix(name("mlp.gate_proj.weight")), gate);
      linear_forward(x, w.matrix(name("mlp.up_proj.weight")), up);
      swiglu_forward(gate, up, act);
      linear_forward(act, w.matrix(name("mlp.down_proj.weight")), mlp);
      rmsnorm_forward(mlp, w.tensor(name("post_attention_layernorm.weight")), eps, normed, rstd);
      x += normed;
    } else {
      x += o;
      rmsnorm_forward(x, w.tensor(name("post_attention_layernorm.weight")), eps, normed, rstd);
      linear_forward(normed, w.matrix(name("mlp.gate_proj.weight")), gate);
      linear_forward(normed, w.matrix(name("mlp.up_proj.weight")), up);
      swiglu_forward(gate, up, act);
      linear_forward(act, w.matrix(name("mlp.down_proj.weight")), mlp);
      x += mlp;
    }
  }
  cache.set_length(first + T);
  const RowMatrix last = last_only ? RowMatrix(x.bottomRows(1)) : RowMatrix();
  rmsnorm_forward(last_only ? last : x, w.tensor("model.norm.weight"), eps, normed, rstd);
  RowMatrix logits;
  linear_forward(normed, w.matrix("lm_head.weight"), logits);
  return logits;
}

void Transformer::attend(int layer, const RowMatrix& q, const KvCache& cache, int first, const AttentionMemory* memory,
                         RowMatrix& out) const {
  const ModelConfig& c = config();
  const int T = static_cast<int>(q.rows());
  const int n = first + T;
  const int heads = c.num_attention_heads, d = c.head_dim(), group = heads / c.num_key_value_heads;
  const float scale = 1.0f / std::sqrt(static_cast<float>(d));
  const LayerKv* mem = memory ? memory->find(layer) : nullptr;
  if (mem && mem->k.rows() == 0) mem = nullptr;  // empty memory: exactly the plain pass
  if (mem && (mem->k.cols() != c.kv_dim() || mem->v.cols() != c.kv_dim() || mem->v.rows() != mem->k.rows()))
    throw Error("attention memory at layer " + std::to_string(layer) + " has shape [" + std::to_string(mem->k.rows()) +
                ", " + std::to_string(mem->k.cols()) + "], expected [M, " + std::to_string(c.kv_dim()) + "]");
  const int M = mem ? static_cast<int>(mem->k.rows()) : 0;
  out.resize(T, c.hidden_size);
  const RowMatrix& K = cache.keys(layer);
  const RowMatrix& V = cache.values(layer);
#pragma omp parallel for schedule(static)
  for (int h = 0; h < heads; ++h) {
    const int g = h / group;
    RowMatrix s = (q.middleCols(h * d, d) * K.block(0, g * d, n, d).transpose()) * scale;
    RowMatrix sm;
    if (mem) sm = (q.middleCols(h * d, d) * mem->k.middleCols(g * d, d).transpose()) * scale;
    for (int i = 0; i < T; ++i) {
      const int visible = first + i + 1;
      const int pos = first + i;
      const bool sees_memory = mem && pos >= memory->query_begin && pos < memory->query_end;
      float m = s.row(i).head(visible).maxCoeff();
      if (sees_memory) m = std::max(m, sm.row(i).maxCoeff());
      float sum = 0.0f;
      for (int j = 0; j < visible; ++j) sum += (s(i, j) = std::exp(s(i, j) - m));
      if (sees_memory)
        for (int j = 0; j < M; ++j) sum += (sm(i, j) = std::exp(sm(i, j) - m));
      else if (mem)
        sm.row(i).setZero();
      const float inv = 1.0f / sum;
      s.row(i).head(visible) *= inv;
      s.row(i).tail(n - visible).setZero();
      if (sees_memory) sm.row(i) *= inv;
    }
    out.middleCols(h * d, d).noalias() = s * V.block(0, g * d, n, d);
    if (mem) out.middleCols(h * d, d).noalias() += sm * mem->v.middleCols(g * d, d);
  }
}

std::vector<LayerKv> Transformer::span_kv(const KvCache& cache, std::span<const int> layers, int begin, int end) const {
  if (begin < 0 || end > cache.length() || begin > end)
    throw Error("span_kv: span [" + std::to_string(begin) + ", " + std::to_string(end) + ") outside the cached " +
                std::to_string(cache.length()) + " tokens");
  std::vector<LayerKv> out;
  for (int l : layers) {
    if (l < 0 || l >= config().num_hidden_layers)
      throw Error("span_kv: layer " + std::to_string(l) + " outside the model's " + std::to_string(config().num_hidden_layers));
    out.push_back({l, cache.keys(l).middleRows(begin, end - begin), cache.values(l).middleRows(begin, end - begin)});
  }
  return out;
}

}  // namespace uniwm::worldmodel
