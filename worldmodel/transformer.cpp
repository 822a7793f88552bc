#include "worldmodel/transformer.h"

#include <malloc.h>
#include <omp.h>

#include "worldmodel/error.h"
#include "worldmodel/layers.h"

namespace uniwm::worldmodel {

namespace {
// A forward allocates activations of megabytes per layer; glibc would map and unmap each one
// (and fault its pages in again), which cost a 784-token 7B-layer prefill a third of its time.
// Buffers up to glibc's largest threshold (32 MiB) are kept on the heap and reused instead.
const bool g_allocator_tuned = [] {
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  return true;
}();
}  // namespace

void set_num_threads(int threads) {
  if (threads < 1) throw Error("thread count must be at least 1");
  omp_set_num_threads(threads);
  Eigen::setNbThreads(threads);
}

int num_threads() { return omp_get_max_threads(); }

RowMatrix Transformer::embed(std::span<const int> tokens, int first, const char* who) const {
  const ModelConfig& c = config();
  const int T = static_cast<int>(tokens.size());
  for (int t = 0; t < T; ++t)
    if (tokens[t] < 0 || tokens[t] >= c.vocab_size)
      throw Error(std::string(who) + ": token id " + std::to_string(tokens[t]) + " at position " + std::to_string(first + t) +
                  " is outside the vocabulary of " + std::to_string(c.vocab_size));
  RowMatrix x(T, c.hidden_size);
  for (int t = 0; t < T; ++t) weights_.embed.row_to(tokens[t], x.row(t).data());
  return x;
}

RowMatrix Transformer::forward(std::span<const int> tokens, KvCache& cache, const AttentionMemory* memory,
                               bool last_only) const {
  const ModelConfig& c = config();
  const int T = static_cast<int>(tokens.size());
  const int first = cache.length();
  if (T == 0) throw Error("forward: no tokens");
  if (first + T > cache.capacity())
    throw Error("forward: sequence of " + std::to_string(first + T) + " tokens exceeds the cache of " + std::to_string(cache.capacity()));
  c.check_positions(first + T, "forward: a sequence");
  RowMatrix x = embed(tokens, first, "forward");
  std::vector<int> positions(T);
  for (int t = 0; t < T; ++t) positions[t] = first + t;
  BlockActivations scratch;
  for (int l = 0; l < c.num_hidden_layers; ++l) {
    const bool published = memory && memory->published_quirks && memory->find(l);
    const BlockAttention attention = [&](const RowMatrix& qn, const RowMatrix& kn, const RowMatrix& v, RowMatrix& out,
                                         std::vector<RowMatrix>*) {
      cache.keys(l).middleRows(first, T) = kn;
      cache.values(l).middleRows(first, T) = v;
      if (!published) return attend(l, qn, cache, first, memory, out);
      // block_forward has left this layer's projections before q/k norm in scratch.qkv.
      RowMatrix q_raw = scratch.qkv[kQProj], k_raw = scratch.qkv[kKProj];
      rope_apply(q_raw, c.num_attention_heads, positions, c.rope_theta);
      rope_apply(k_raw, c.num_key_value_heads, positions, c.rope_theta);
      cache.raw_keys(l).middleRows(first, T) = k_raw;
      attend_published(l, q_raw, cache, first, T, *memory, out);
    };
    block_forward(c, weights_.layers[l], lora_ ? &lora_->layers[l] : nullptr, lora_ ? lora_->scale : 0.0f, positions, attention, x,
                  scratch, false);
  }
  cache.set_length(first + T);
  const RowMatrix last = last_only ? RowMatrix(x.bottomRows(1)) : RowMatrix();
  RowMatrix normed, logits;
  Vector rstd;
  rmsnorm_forward(last_only ? last : x, weights_.final_norm, static_cast<float>(c.rms_norm_eps), normed, rstd);
  linear_forward(normed, weights_.lm_head, logits);
  return logits;
}

RowMatrix Transformer::forward_sequence(std::span<const int> tokens, const LoraWeights* lora, TrainingActivations* acts) const {
  const ModelConfig& c = config();
  const int T = static_cast<int>(tokens.size());
  if (T == 0) throw Error("training: empty sequence");
  c.check_positions(T, "training: a sequence");
  RowMatrix x = embed(tokens, 0, "training");
  std::vector<int> positions(T);
  for (int t = 0; t < T; ++t) positions[t] = t;
  const BlockAttention attention = [&](const RowMatrix& qn, const RowMatrix& kn, const RowMatrix& v, RowMatrix& out,
                                       std::vector<RowMatrix>* probs) {
    causal_attention(qn, kn, v, 0, {}, c.num_attention_heads, c.num_key_value_heads, out, probs);
  };
  BlockActivations scratch;
  if (acts) acts->layers.resize(static_cast<std::size_t>(c.num_hidden_layers));
  for (int l = 0; l < c.num_hidden_layers; ++l)
    block_forward(c, weights_.layers[l], lora ? &lora->layers[l] : nullptr, lora ? lora->scale : 0.0f, positions, attention, x,
                  acts ? acts->layers[l] : scratch, acts != nullptr);
  RowMatrix normed, logits;
  Vector rstd;
  rmsnorm_forward(x, weights_.final_norm, static_cast<float>(c.rms_norm_eps), normed, rstd);
  linear_forward(normed, weights_.lm_head, logits);
  if (acts) {
    acts->final_in = std::move(x);
    acts->final_normed = std::move(normed);
    acts->final_rstd = std::move(rstd);
  }
  return logits;
}

void Transformer::attend(int layer, const RowMatrix& q, const KvCache& cache, int first, const AttentionMemory* memory,
                         RowMatrix& out) const {
  const ModelConfig& c = config();
  const LayerKv* mem = memory ? memory->find(layer) : nullptr;
  if (mem && mem->k.rows() > 0 && (mem->k.cols() != c.kv_dim() || mem->v.cols() != c.kv_dim() || mem->v.rows() != mem->k.rows()))
    throw Error("attention memory at layer " + std::to_string(layer) + " has shape [" + std::to_string(mem->k.rows()) +
                ", " + std::to_string(mem->k.cols()) + "], expected [M, " + std::to_string(c.kv_dim()) + "]");
  MemoryKv m;
  if (mem) m = {&mem->k, &mem->v, memory->query_begin, memory->query_end};
  if (mem && memory->replace_queries) {
    RowMatrix replaced = q;
    replace_queries_by_memory(replaced, first, m, c.num_attention_heads, c.num_key_value_heads);
    causal_attention(replaced, cache.keys(layer), cache.values(layer), first, MemoryKv{}, c.num_attention_heads, c.num_key_value_heads,
                     out, nullptr);
    return;
  }
  causal_attention(q, cache.keys(layer), cache.values(layer), first, m, c.num_attention_heads, c.num_key_value_heads, out, nullptr);
}

void Transformer::attend_published(int layer, const RowMatrix& q, const KvCache& cache, int first, int tokens,
                                   const AttentionMemory& memory, RowMatrix& out) const {
  const ModelConfig& c = config();
  if (tokens > 1 && first != 0)
    throw Error("published-code memory compatibility: " + std::to_string(tokens) + " tokens at position " + std::to_string(first) +
                " (memory_bank.py only prefills from position 0, then decodes one token at a time)");
  RowMatrix queries = q;
  const LayerKv* mem = memory.find(layer);
  if (memory.replace_queries && mem && mem->k.rows() > 0)
    replace_queries_by_memory(queries, first, MemoryKv{&mem->k, &mem->v, memory.query_begin, memory.query_end}, c.num_attention_heads,
                              c.num_key_value_heads);
  if (tokens > 1) {  // the causal mask's first copy: the normed keys of positions 0 .. i
    causal_attention(queries, cache.keys(layer), cache.values(layer), first, MemoryKv{}, c.num_attention_heads, c.num_key_value_heads,
                     out, nullptr);
    return;
  }
  // One token (no mask): the normed and the un-normed key of every position, each with its value.
  const int n = first + 1;
  RowMatrix keys(2 * n, c.kv_dim()), values(2 * n, c.kv_dim());
  keys.topRows(n) = cache.keys(layer).topRows(n);
  keys.bottomRows(n) = cache.raw_keys(layer).topRows(n);
  values.topRows(n) = cache.values(layer).topRows(n);
  values.bottomRows(n) = cache.values(layer).topRows(n);
  causal_attention(queries, keys, values, 2 * n - 1, MemoryKv{}, c.num_attention_heads, c.num_key_value_heads, out, nullptr);
}

std::vector<LayerKv> Transformer::span_kv(const KvCache& cache, std::span<const int> layers, int begin, int end, bool raw_keys) const {
  if (begin < 0 || end > cache.length() || begin > end)
    throw Error("span_kv: span [" + std::to_string(begin) + ", " + std::to_string(end) + ") outside the cached " +
                std::to_string(cache.length()) + " tokens");
  std::vector<LayerKv> out;
  for (int l : layers) {
    if (l < 0 || l >= config().num_hidden_layers)
      throw Error("span_kv: layer " + std::to_string(l) + " outside the model's " + std::to_string(config().num_hidden_layers));
    out.push_back({l, (raw_keys ? cache.raw_keys(l) : cache.keys(l)).middleRows(begin, end - begin), cache.values(l).middleRows(begin, end - begin)});
  }
  return out;
}

}  // namespace uniwm::worldmodel
