#pragma once
// The transformer's building blocks, each forward beside its backward (llm.c style). Rows are
// tokens; matrices are row-major floats. Backward functions add into their gradient outputs.
#include <Eigen/Core>
#include <span>
#include <vector>

#include "worldmodel/parameters.h"
#include "worldmodel/weight_matrix.h"

namespace uniwm::worldmodel {

using Vector = Eigen::VectorXf;

// y = x W^T for a weight W [out, in].
void linear_forward(const RowMatrix& x, const WeightMatrix& w, RowMatrix& y);
// dx += dy W (when dx is given), dW += dy^T x (when dw is given).
void linear_backward(const RowMatrix& dy, const RowMatrix& x, const WeightMatrix& w, RowMatrix* dx, MatrixMap* dw);

// RMSNorm over each row: y = x / sqrt(mean(x^2) + eps) * w. rstd: one per row.
void rmsnorm_forward(const RowMatrix& x, std::span<const float> w, float eps, RowMatrix& y, Vector& rstd);
void rmsnorm_backward(const RowMatrix& dy, const RowMatrix& x, std::span<const float> w, const Vector& rstd,
                      RowMatrix& dx, std::span<float> dw);

// LayerNorm over each head's slice (head_dim) without built-in affine, then the per-head affine
// y = n * w[h] + b[h] of Chameleon's q/k norm. n and rstd ([T, heads]) are kept for backward.
void headnorm_forward(const RowMatrix& x, int heads, std::span<const float> w, std::span<const float> b, float eps,
                      RowMatrix& y, RowMatrix& n, RowMatrix& rstd);
void headnorm_backward(const RowMatrix& dy, const RowMatrix& n, const RowMatrix& rstd, int heads,
                       std::span<const float> w, RowMatrix& dx, std::span<float> dw, std::span<float> db);

// Rotate-half RoPE on every head of x in place, token t at positions[t]. inverse = true applies
// the transpose (its own backward).
void rope_apply(RowMatrix& x, int heads, std::span<const int> positions, double theta, bool inverse = false);

// a = silu(g) * u.
void swiglu_forward(const RowMatrix& g, const RowMatrix& u, RowMatrix& a);
void swiglu_backward(const RowMatrix& da, const RowMatrix& g, const RowMatrix& u, RowMatrix& dg, RowMatrix& du);

// Memory K/V that queries at positions [query_begin, query_end) attend to besides the sequence
// (the paper's memory-augmented attention); null k: none.
struct MemoryKv {
  const RowMatrix* k = nullptr;
  const RowMatrix* v = nullptr;
  int query_begin = 0, query_end = 0;
};

// Queries attend in blocks of this many positions, aligned to absolute positions, so a prompt
// resumed at a multiple of it (a reused prefix) gives the outputs of running it whole, bit for bit.
inline constexpr int kAttentionQueryBlock = 16;
// The one attention kernel of inference and training: T queries (rows of q) at positions
// first ... first + T - 1 attend causally to rows [0, first + T) of k and v (a KV cache may hold
// more rows; they are ignored) and, where memory says so, to the memory rows; grouped-query
// heads. probs (when given) keeps each head's probabilities over the sequence, [T, first + T].
void causal_attention(const RowMatrix& q, const RowMatrix& k, const RowMatrix& v, int first, const MemoryKv& memory, int heads,
                      int kv_heads, RowMatrix& out, std::vector<RowMatrix>* probs);
// The published code's use of the memory (memory_bank.py): each query at a position in
// [query_begin, query_end) (rows of q are positions first ...) is replaced by its attention
// over the memory rows alone (no mask, scale 1 / sqrt(head_dim), grouped-query heads).
void replace_queries_by_memory(RowMatrix& q, int first, const MemoryKv& memory, int heads, int kv_heads);
// Causal self-attention of a full sequence (first = 0, no memory), keeping the probabilities
// ([heads] x [T, T]) for backward.
void attention_forward(const RowMatrix& q, const RowMatrix& k, const RowMatrix& v, int heads, int kv_heads,
                       RowMatrix& out, std::vector<RowMatrix>& p);
void attention_backward(const RowMatrix& dout, const RowMatrix& q, const RowMatrix& k, const RowMatrix& v, int heads,
                        int kv_heads, const std::vector<RowMatrix>& p, RowMatrix& dq, RowMatrix& dk, RowMatrix& dv);

}  // namespace uniwm::worldmodel
