#include "worldmodel/losses.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

double weight_sum(const std::vector<LossTarget>& targets) {
  double s = 0.0;
  for (const auto& t : targets) s += t.weight;
  return s;
}

void check_target(const RowMatrix& logits, const LossTarget& t, Segment ids, const char* term) {
  if (t.position < 0 || t.position >= logits.rows())
    throw Error(std::string(term) + ": target position " + std::to_string(t.position) + " outside the " +
                std::to_string(logits.rows()) + " logits rows");
  if (!ids.contains(t.target))
    throw Error(std::string(term) + ": target id " + std::to_string(t.target) + " at position " + std::to_string(t.position) +
                " outside ids [" + std::to_string(ids.offset) + ", " + std::to_string(ids.offset + ids.size) + ")");
}

// Softmax cross-entropy over logits[row, ids] with label smoothing; adds gradient * g.
double softmax_ce(const RowMatrix& logits, int row, Segment ids, int target, float smoothing, double g, RowMatrix* dlogits) {
  const auto z = logits.row(row).segment(ids.offset, ids.size);
  const double mx = z.maxCoeff();
  thread_local std::vector<double> e;  // exp(z - max), reused for the gradient's probabilities
  e.resize(static_cast<std::size_t>(ids.size));
  double sum = 0.0;
  for (int j = 0; j < ids.size; ++j) sum += (e[j] = std::exp(z[j] - mx));
  const double lse = mx + std::log(sum);
  const double uniform = smoothing / ids.size;
  double loss = -(1.0 - smoothing) * (z[target - ids.offset] - lse);
  if (smoothing > 0.0f) {
    double mean_z = 0.0;
    for (int j = 0; j < ids.size; ++j) mean_z += z[j];
    loss += -smoothing * (mean_z / ids.size - lse);
  }
  if (dlogits) {
    for (int j = 0; j < ids.size; ++j) {
      const double p = e[j] / sum;
      const double y = (j == target - ids.offset ? 1.0 - smoothing : 0.0) + uniform;
      (*dlogits)(row, ids.offset + j) += static_cast<float>(g * (p - y));
    }
  }
  return loss;
}

// The weighted cross-entropy sum of one term's targets (checked first: nothing throws inside
// the parallel loop). Targets on distinct rows run in parallel, each writing only its own row of
// dlogits; the per-target values are summed in order, so the result is the same for any thread
// count.
double term_cross_entropy(const RowMatrix& logits, const std::vector<LossTarget>& targets, Segment ids, float smoothing, double scale,
                          const char* term, RowMatrix* dlogits) {
  const double ws = weight_sum(targets);
  for (const auto& t : targets) check_target(logits, t, ids, term);
  if (ws <= 0) return 0.0;
  std::vector<int> rows;
  rows.reserve(targets.size());
  for (const auto& t : targets) rows.push_back(t.position);
  std::sort(rows.begin(), rows.end());
  const bool distinct = std::adjacent_find(rows.begin(), rows.end()) == rows.end();
  std::vector<double> each(targets.size(), 0.0);
  const auto n = static_cast<std::ptrdiff_t>(targets.size());
#pragma omp parallel for schedule(static) if (distinct && n >= 16)
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    const LossTarget& t = targets[static_cast<std::size_t>(i)];
    each[static_cast<std::size_t>(i)] = t.weight * softmax_ce(logits, t.position, ids, t.target, smoothing, scale * t.weight / ws, dlogits);
  }
  double v = 0.0;
  for (double e : each) v += e;
  return v / ws;
}

}  // namespace

LossValues compute_losses(const RowMatrix& logits, const LossSpec& spec, RowMatrix* dlogits) {
  LossValues out;
  const Segment all{0, static_cast<int>(logits.cols())};
  for (const auto& term : spec.cross_entropy) {
    const double v = term_cross_entropy(logits, term.targets, all, term.label_smoothing, term.scale, "cross-entropy", dlogits);
    out.cross_entropy.push_back(v);
    out.total += term.scale * v;
  }
  for (const auto& term : spec.restricted) {
    if (term.ids.size <= 0 || term.ids.offset < 0 || term.ids.offset + term.ids.size > logits.cols())
      throw Error("restricted cross-entropy: id subset outside the vocabulary");
    const double v = term_cross_entropy(logits, term.targets, term.ids, term.label_smoothing, term.scale, "restricted cross-entropy", dlogits);
    out.restricted.push_back(v);
    out.total += term.scale * v;
  }
  for (const auto& term : spec.decisions) {
    for (Segment g : {term.first, term.second})
      if (g.size <= 0 || g.offset < 0 || g.offset + g.size > logits.cols()) throw Error("group decision: id group outside the vocabulary");
    if (term.first.offset < term.second.offset + term.second.size && term.second.offset < term.first.offset + term.first.size)
      throw Error("group decision: the two id groups overlap");
    double ws = 0.0;
    for (const auto& t : term.targets) ws += t.weight;
    double v = 0.0;
    for (const auto& t : term.targets) {
      if (t.position < 0 || t.position >= logits.rows())
        throw Error("group decision: target position " + std::to_string(t.position) + " outside the " + std::to_string(logits.rows()) +
                    " logits rows");
      const auto z = logits.row(t.position);
      double mx = -1e300;
      for (Segment g : {term.first, term.second}) mx = std::max(mx, static_cast<double>(z.segment(g.offset, g.size).maxCoeff()));
      auto mass = [&](Segment g) {
        double m = 0.0;
        for (int j = 0; j < g.size; ++j) m += std::exp(z[g.offset + j] - mx);
        return m;
      };
      const double m1 = mass(term.first), m2 = mass(term.second), total = m1 + m2;
      const Segment chosen = t.first ? term.first : term.second;
      const double m_chosen = t.first ? m1 : m2;
      v += t.weight * (std::log(total) - std::log(m_chosen));
      if (dlogits && ws > 0) {
        // d/dz_i [log total - log m_chosen] = p_i / total - [i in chosen] p_i / m_chosen
        const double g = term.scale * t.weight / ws;
        for (Segment s : {term.first, term.second})
          for (int j = 0; j < s.size; ++j) {
            const int id = s.offset + j;
            const double p = std::exp(z[id] - mx);
            const double own = (s.offset == chosen.offset) ? p / m_chosen : 0.0;
            (*dlogits)(t.position, id) += static_cast<float>(g * (p / total - own));
          }
      }
    }
    v = ws > 0 ? v / ws : 0.0;
    out.decisions.push_back(v);
    out.total += term.scale * v;
  }
  for (const auto& term : spec.codebook) {
    if (!term.distance || term.distance->rows() != term.ids.size || term.distance->cols() != term.ids.size)
      throw Error("codebook distance: distance matrix must be [K, K] for the " + std::to_string(term.ids.size) + " code ids");
    if (term.ids.offset < 0 || term.ids.offset + term.ids.size > logits.cols())
      throw Error("codebook distance: code ids outside the vocabulary");
    const double ws = weight_sum(term.targets);
    double v = 0.0;
    const int K = term.ids.size;
    std::vector<double> p(K);
    for (const auto& t : term.targets) {
      check_target(logits, t, term.ids, "codebook distance");
      const auto z = logits.row(t.position).segment(term.ids.offset, K);
      const double mx = z.maxCoeff();
      double sum = 0.0;
      for (int j = 0; j < K; ++j) sum += (p[j] = std::exp(z[j] - mx));
      const auto drow = term.distance->row(t.target - term.ids.offset);
      double expected = 0.0;
      for (int j = 0; j < K; ++j) expected += (p[j] /= sum) * drow[j];
      v += t.weight * expected;
      if (dlogits && ws > 0) {
        const double g = term.scale * t.weight / ws;
        for (int j = 0; j < K; ++j) (*dlogits)(t.position, term.ids.offset + j) += static_cast<float>(g * p[j] * (drow[j] - expected));
      }
    }
    v = ws > 0 ? v / ws : 0.0;
    out.codebook.push_back(v);
    out.total += term.scale * v;
  }
  return out;
}

RowMatrix codebook_distances(const RowMatrix& codebook, bool squared) {
  const Eigen::VectorXf sq = codebook.rowwise().squaredNorm();
  RowMatrix d = (-2.0f * codebook * codebook.transpose()).eval();
  d.colwise() += sq;
  d.rowwise() += sq.transpose();
  d = d.cwiseMax(0.0f);
  d.diagonal().setZero();
  if (!squared) d = d.cwiseSqrt();
  return d;
}

}  // namespace uniwm::worldmodel
