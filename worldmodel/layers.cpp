#include "worldmodel/layers.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace uniwm::worldmodel {

namespace {
// Fewer rows (a decoded token) stay on one thread: a parallel region would cost more than it saves.
constexpr Eigen::Index kParallelRows = 8;
}  // namespace

void linear_forward(const RowMatrix& x, const WeightMatrix& w, RowMatrix& y) { w.multiply_transposed(x, y); }

void linear_backward(const RowMatrix& dy, const RowMatrix& x, const WeightMatrix& w, RowMatrix* dx, MatrixMap* dw) {
  if (dx) w.add_product(dy, *dx);
  if (dw) w.add_weight_gradient(dy, x, *dw);
}

void rmsnorm_forward(const RowMatrix& x, std::span<const float> w, float eps, RowMatrix& y, Vector& rstd) {
  const Eigen::Index T = x.rows(), H = x.cols();
  y.resize(T, H);
  rstd.resize(T);
  Eigen::Map<const Eigen::RowVectorXf> wv(w.data(), H);
  // The row-wise parts run a row per thread: the same arithmetic per row for any thread count.
#pragma omp parallel for schedule(static) if (T >= kParallelRows)
  for (Eigen::Index t = 0; t < T; ++t) {
    const double ms = x.row(t).cast<double>().squaredNorm() / static_cast<double>(H);
    rstd[t] = static_cast<float>(1.0 / std::sqrt(ms + eps));
    y.row(t) = (x.row(t) * rstd[t]).cwiseProduct(wv);
  }
}

void rmsnorm_backward(const RowMatrix& dy, const RowMatrix& x, std::span<const float> w, const Vector& rstd,
                      RowMatrix& dx, std::span<float> dw) {
  const Eigen::Index T = x.rows(), H = x.cols();
  Eigen::Map<const Eigen::RowVectorXf> wv(w.data(), H);
  Eigen::Map<Eigen::RowVectorXf> dwv(dw.data(), H);
  for (Eigen::Index t = 0; t < T; ++t) {
    const float r = rstd[t];
    dwv += dy.row(t).cwiseProduct(x.row(t)) * r;
    const Eigen::RowVectorXf g = dy.row(t).cwiseProduct(wv);
    const float dot = g.dot(x.row(t));
    dx.row(t) += g * r - x.row(t) * (r * r * r * dot / static_cast<float>(H));
  }
}

void headnorm_forward(const RowMatrix& x, int heads, std::span<const float> w, std::span<const float> b, float eps,
                      RowMatrix& y, RowMatrix& n, RowMatrix& rstd) {
  const Eigen::Index T = x.rows();
  const int d = static_cast<int>(x.cols()) / heads;
  y.resize(T, x.cols());
  n.resize(T, x.cols());
  rstd.resize(T, heads);
#pragma omp parallel for schedule(static) if (T >= kParallelRows)
  for (Eigen::Index t = 0; t < T; ++t) {
    for (int h = 0; h < heads; ++h) {
      const auto xs = x.row(t).segment(h * d, d);
      const double mean = xs.cast<double>().mean();
      const double var = (xs.cast<double>().array() - mean).square().mean();
      const float r = static_cast<float>(1.0 / std::sqrt(var + eps));
      rstd(t, h) = r;
      for (int i = 0; i < d; ++i) {
        const float ni = (xs[i] - static_cast<float>(mean)) * r;
        n(t, h * d + i) = ni;
        y(t, h * d + i) = ni * w[h * d + i] + b[h * d + i];
      }
    }
  }
}

void headnorm_backward(const RowMatrix& dy, const RowMatrix& n, const RowMatrix& rstd, int heads,
                       std::span<const float> w, RowMatrix& dx, std::span<float> dw, std::span<float> db) {
  const Eigen::Index T = dy.rows();
  const int d = static_cast<int>(dy.cols()) / heads;
  std::vector<float> dn(d);
  for (Eigen::Index t = 0; t < T; ++t) {
    for (int h = 0; h < heads; ++h) {
      float mean_dn = 0.0f, mean_dn_n = 0.0f;
      for (int i = 0; i < d; ++i) {
        const int c = h * d + i;
        db[c] += dy(t, c);
        dw[c] += dy(t, c) * n(t, c);
        dn[i] = dy(t, c) * w[c];
        mean_dn += dn[i];
        mean_dn_n += dn[i] * n(t, c);
      }
      mean_dn /= d;
      mean_dn_n /= d;
      const float r = rstd(t, h);
      for (int i = 0; i < d; ++i) dx(t, h * d + i) += r * (dn[i] - mean_dn - n(t, h * d + i) * mean_dn_n);
    }
  }
}

void rope_apply(RowMatrix& x, int heads, std::span<const int> positions, double theta, bool inverse) {
  const int d = static_cast<int>(x.cols()) / heads;
  const int half = d / 2;
  std::vector<double> inv_freq(half);
  for (int i = 0; i < half; ++i) inv_freq[i] = 1.0 / std::pow(theta, (2.0 * i) / d);
#pragma omp parallel for schedule(static) if (x.rows() >= kParallelRows)
  for (Eigen::Index t = 0; t < x.rows(); ++t) {
    std::vector<float> cosv(half), sinv(half);
    for (int i = 0; i < half; ++i) {
      const double angle = positions[t] * inv_freq[i];
      cosv[i] = static_cast<float>(std::cos(angle));
      sinv[i] = static_cast<float>(inverse ? -std::sin(angle) : std::sin(angle));
    }
    float* row = x.row(t).data();
    for (int h = 0; h < heads; ++h) {
      float* v = row + h * d;
      for (int i = 0; i < half; ++i) {
        const float a = v[i], b = v[i + half];
        v[i] = a * cosv[i] - b * sinv[i];
        v[i + half] = b * cosv[i] + a * sinv[i];
      }
    }
  }
}

namespace {
inline float sigmoid(float x) { return 1.0f / (1.0f + std::exp(-x)); }
}  // namespace

void swiglu_forward(const RowMatrix& g, const RowMatrix& u, RowMatrix& a) {
  a.resize(g.rows(), g.cols());
  const float* gp = g.data();
  const float* up = u.data();
  float* ap = a.data();
  const Eigen::Index n = g.size();
#pragma omp parallel for schedule(static) if (g.rows() >= kParallelRows)
  for (Eigen::Index i = 0; i < n; ++i) ap[i] = gp[i] * sigmoid(gp[i]) * up[i];
}

void swiglu_backward(const RowMatrix& da, const RowMatrix& g, const RowMatrix& u, RowMatrix& dg, RowMatrix& du) {
  for (Eigen::Index i = 0; i < g.size(); ++i) {
    const float x = g.data()[i], s = sigmoid(x);
    const float silu = x * s;
    du.data()[i] += da.data()[i] * silu;
    dg.data()[i] += da.data()[i] * u.data()[i] * s * (1.0f + x * (1.0f - s));
  }
}

void replace_queries_by_memory(RowMatrix& q, int first, const MemoryKv& memory, int heads, int kv_heads) {
  const int T = static_cast<int>(q.rows());
  const int begin = std::max(memory.query_begin - first, 0), end = std::min(memory.query_end - first, T);
  if (begin >= end || !memory.k || memory.k->rows() == 0) return;
  const int d = static_cast<int>(q.cols()) / heads, group = heads / kv_heads, n = end - begin;
  const float scale = 1.0f / std::sqrt(static_cast<float>(d));
  for (int h = 0; h < heads; ++h) {
    const int kvh = h / group;
    RowMatrix s = (q.block(begin, h * d, n, d) * memory.k->middleCols(kvh * d, d).transpose()) * scale;
    for (int r = 0; r < n; ++r) {
      auto row = s.row(r);
      row = (row.array() - row.maxCoeff()).exp();
      row /= row.sum();
    }
    q.block(begin, h * d, n, d) = s * memory.v->middleCols(kvh * d, d);
  }
}

void causal_attention(const RowMatrix& q, const RowMatrix& k, const RowMatrix& v, int first, const MemoryKv& memory, int heads,
                      int kv_heads, RowMatrix& out, std::vector<RowMatrix>* probs) {
  const int T = static_cast<int>(q.rows());
  const int n = first + T;
  const int d = static_cast<int>(q.cols()) / heads, group = heads / kv_heads;
  const float scale = 1.0f / std::sqrt(static_cast<float>(d));
  const RowMatrix* mk = memory.k && memory.k->rows() > 0 ? memory.k : nullptr;  // empty memory: exactly the plain pass
  const int M = mk ? static_cast<int>(mk->rows()) : 0;
  out.resize(T, q.cols());
  if (probs) probs->resize(heads);
  // Heads write disjoint columns: parallel and still bit-identical for any thread count.
#pragma omp parallel for schedule(static)
  for (int h = 0; h < heads; ++h) {
    const int g = h / group;
    // Each thread keeps its score matrix between heads and calls (a long prompt's are tens of
    // MB); training keeps every head's, so it gets its own.
    thread_local RowMatrix reused;
    RowMatrix owned;
    RowMatrix& s = probs ? owned : reused;
    s.resize(T, n);
    RowMatrix sm(mk ? T : 0, M);
    // Query blocks end at multiples of kAttentionQueryBlock positions and take only the keys
    // their rows can see: a block's products are the same in whichever run computes it (a whole
    // prompt, or the rest after a reused prefix that ends on a block boundary).
    for (int i0 = 0; i0 < T;) {
      const int i1 = std::min(T, ((first + i0) / kAttentionQueryBlock + 1) * kAttentionQueryBlock - first);
      const int rows = i1 - i0, keys = first + i1;
      const auto qb = q.block(i0, h * d, rows, d);
      s.block(i0, 0, rows, keys).noalias() = (qb * k.block(0, g * d, keys, d).transpose()) * scale;
      if (mk) sm.middleRows(i0, rows).noalias() = (qb * mk->middleCols(g * d, d).transpose()) * scale;
      for (int i = i0; i < i1; ++i) {
        const int visible = first + i + 1;
        const int pos = first + i;
        const bool sees_memory = mk && pos >= memory.query_begin && pos < memory.query_end;
        float m = s.row(i).head(visible).maxCoeff();
        if (sees_memory) m = std::max(m, sm.row(i).maxCoeff());
        float sum = 0.0f;
        for (int j = 0; j < visible; ++j) sum += (s(i, j) = std::exp(s(i, j) - m));
        if (sees_memory)
          for (int j = 0; j < M; ++j) sum += (sm(i, j) = std::exp(sm(i, j) - m));
        else if (mk)
          sm.row(i).setZero();
        const float inv = 1.0f / sum;
        s.row(i).head(visible) *= inv;
        s.row(i).tail(n - visible).setZero();
        if (sees_memory) sm.row(i) *= inv;
      }
      out.block(i0, h * d, rows, d).noalias() = s.block(i0, 0, rows, keys) * v.block(0, g * d, keys, d);
      if (mk) out.block(i0, h * d, rows, d).noalias() += sm.middleRows(i0, rows) * memory.v->middleCols(g * d, d);
      i0 = i1;
    }
    if (probs) (*probs)[h] = std::move(s);
  }
}

void attention_forward(const RowMatrix& q, const RowMatrix& k, const RowMatrix& v, int heads, int kv_heads,
                       RowMatrix& out, std::vector<RowMatrix>& p) {
  causal_attention(q, k, v, 0, {}, heads, kv_heads, out, &p);
}

void attention_backward(const RowMatrix& dout, const RowMatrix& q, const RowMatrix& k, const RowMatrix& v, int heads,
                        int kv_heads, const std::vector<RowMatrix>& p, RowMatrix& dq, RowMatrix& dk, RowMatrix& dv) {
  const int d = static_cast<int>(q.cols()) / heads;
  const int group = heads / kv_heads;
  const float scale = 1.0f / std::sqrt(static_cast<float>(d));
  // One thread per key/value group: the heads sharing dk/dv columns accumulate in order.
#pragma omp parallel for schedule(static)
  for (int g = 0; g < kv_heads; ++g)
  for (int h = g * group; h < (g + 1) * group; ++h) {
    const RowMatrix& P = p[h];
    const auto dO = dout.middleCols(h * d, d);
    dv.middleCols(g * d, d).noalias() += P.transpose() * dO;
    RowMatrix dP = dO * v.middleCols(g * d, d).transpose();
    // dS = P * (dP - rowsum(dP * P)); masked entries have P = 0.
    const Eigen::VectorXf rows = dP.cwiseProduct(P).rowwise().sum();
    RowMatrix dS = P.cwiseProduct(dP.colwise() - rows) * scale;
    dq.middleCols(h * d, d).noalias() += dS * k.middleCols(g * d, d);
    dk.middleCols(g * d, d).noalias() += dS.transpose() * q.middleCols(h * d, d);
  }
}

}  // namespace uniwm::worldmodel
