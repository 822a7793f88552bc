#include "memory/hierarchical_memory.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <numeric>

#include "worldmodel/error.h"

namespace uniwm::memory {

nlohmann::json MemoryConfig::to_json() const {
  return {{"layers", layers},           {"top_k", top_k},
          {"gamma", gamma},             {"history_scale", history_scale},
          {"current_scale", current_scale}, {"current_span_only", current_span_only}};
}

MemoryConfig MemoryConfig::from_json(const nlohmann::json& j, const std::string& where) {
  static const char* const known[] = {"layers", "top_k", "gamma", "history_scale", "current_scale", "current_span_only"};
  for (auto it = j.begin(); it != j.end(); ++it)
    if (std::find_if(std::begin(known), std::end(known), [&](const char* k) { return it.key() == k; }) == std::end(known))
      throw Error(where + ": unknown memory field '" + it.key() + "'");
  MemoryConfig c;
  try {
    c.layers = j.value("layers", c.layers);
    c.top_k = j.value("top_k", c.top_k);
    c.gamma = j.value("gamma", c.gamma);
    c.history_scale = j.value("history_scale", c.history_scale);
    c.current_scale = j.value("current_scale", c.current_scale);
    c.current_span_only = j.value("current_span_only", c.current_span_only);
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": invalid memory config: " + e.what());
  }
  if (c.top_k < 0) throw Error(where + ": field 'top_k' must be >= 0");
  if (!(c.gamma >= 0)) throw Error(where + ": field 'gamma' must be >= 0");
  return c;
}

MemoryConfig MemoryConfig::published_code() {
  MemoryConfig c;
  c.layers = {7, 13, 19, 25, 31};
  c.gamma = 0.3;
  c.history_scale = 0.1f;
  c.current_scale = 0.1f;
  c.current_span_only = true;
  return c;
}

std::vector<int> spread_layers(int num_layers, int count) {
  if (num_layers <= 0 || count <= 0) throw Error("spread_layers: layer and memory counts must be positive");
  count = std::min(count, num_layers);
  if (count == 1) return {num_layers - 1};
  std::vector<int> out;
  for (int i = 0; i < count; ++i) out.push_back(static_cast<int>((static_cast<long>(i) * (num_layers - 1)) / (count - 1)));
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

const LayerKv* IntraStepMemory::find(int layer) const {
  for (const auto& l : layers)
    if (l.layer == layer) return &l;
  return nullptr;
}

void CrossStepBank::append(IntraStepMemory entry) {
  if (!entries_.empty() && entry.step <= entries_.back().step)
    throw Error("cross-step bank: step " + std::to_string(entry.step) + " appended after step " +
                std::to_string(entries_.back().step) + " (steps must increase)");
  entries_.push_back(std::move(entry));
}

double cosine_similarity(const RowMatrix& a, const RowMatrix& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols())
    throw Error("cosine similarity of keys with shapes [" + std::to_string(a.rows()) + ", " + std::to_string(a.cols()) + "] and [" +
                std::to_string(b.rows()) + ", " + std::to_string(b.cols()) + "]");
  double dot = 0, na = 0, nb = 0;
  for (Eigen::Index i = 0; i < a.size(); ++i) {
    dot += static_cast<double>(a.data()[i]) * b.data()[i];
    na += static_cast<double>(a.data()[i]) * a.data()[i];
    nb += static_cast<double>(b.data()[i]) * b.data()[i];
  }
  return (na > 0 && nb > 0) ? dot / std::sqrt(na * nb) : 0.0;
}

worldmodel::AttentionMemory fuse(const IntraStepMemory& current, const CrossStepBank& bank, const MemoryConfig& config,
                                 FusionTrace* trace) {
  worldmodel::AttentionMemory out;
  if (trace) trace->per_layer.assign(current.layers.size(), {});
  for (std::size_t li = 0; li < current.layers.size(); ++li) {
    const LayerKv& cur = current.layers[li];
    struct Candidate {
      const LayerKv* kv;
      int step;
      double sim;
    };
    std::vector<Candidate> candidates;
    for (const auto& past : bank.entries()) {
      if (past.step >= current.step) continue;  // only the past
      const LayerKv* kv = past.find(cur.layer);
      if (!kv) throw Error("cross-step bank: step " + std::to_string(past.step) + " has no entry for layer " + std::to_string(cur.layer));
      candidates.push_back({kv, past.step, cosine_similarity(cur.k, kv->k)});
    }
    // Highest similarity first; ties go to the more recent step.
    std::stable_sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
      return a.sim != b.sim ? a.sim > b.sim : a.step > b.step;
    });
    if (static_cast<int>(candidates.size()) > config.top_k) candidates.resize(config.top_k);
    // alpha_m = exp(-gamma (t - t_m)) / sum over the selected.
    std::vector<double> alpha(candidates.size());
    double z = 0;
    for (std::size_t m = 0; m < candidates.size(); ++m) z += (alpha[m] = std::exp(-config.gamma * (current.step - candidates[m].step)));
    for (auto& a : alpha) a /= z;
    const Eigen::Index rows = cur.k.rows() * static_cast<Eigen::Index>(1 + candidates.size());
    LayerKv fused{cur.layer, RowMatrix(rows, cur.k.cols()), RowMatrix(rows, cur.v.cols())};
    const float cur_scale = candidates.empty() ? 1.0f : config.current_scale;
    fused.k.topRows(cur.k.rows()) = cur.k * cur_scale;
    fused.v.topRows(cur.v.rows()) = cur.v * cur_scale;
    for (std::size_t m = 0; m < candidates.size(); ++m) {
      const LayerKv& kv = *candidates[m].kv;
      if (kv.v.rows() != cur.v.rows() || kv.v.cols() != cur.v.cols())
        throw Error("cross-step bank: step " + std::to_string(candidates[m].step) + " layer " + std::to_string(cur.layer) + " values have another shape");
      const float w = static_cast<float>(alpha[m]) * config.history_scale;
      fused.k.middleRows(cur.k.rows() * static_cast<Eigen::Index>(m + 1), cur.k.rows()) = kv.k * w;
      fused.v.middleRows(cur.v.rows() * static_cast<Eigen::Index>(m + 1), cur.v.rows()) = kv.v * w;
      if (trace) trace->per_layer[li].push_back({candidates[m].step, candidates[m].sim, alpha[m]});
    }
    out.layers.push_back(std::move(fused));
  }
  return out;
}

}  // namespace uniwm::memory
