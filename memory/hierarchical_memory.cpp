#include "memory/hierarchical_memory.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <numeric>
#include <sstream>

#include "worldmodel/error.h"
#include "worldmodel/json_file.h"

namespace uniwm::memory {

nlohmann::json MemoryConfig::to_json() const {
  return {{"layers", layers},           {"top_k", top_k},
          {"gamma", gamma},             {"history_scale", history_scale},
          {"current_scale", current_scale}, {"current_span_only", current_span_only},
          {"replace_queries", replace_queries}, {"published_quirks", published_quirks}};
}

MemoryConfig MemoryConfig::from_json(const nlohmann::json& j, const std::string& where) {
  worldmodel::reject_unknown_keys(j, {"layers", "top_k", "gamma", "history_scale", "current_scale", "current_span_only", "replace_queries", "published_quirks"}, where, "memory");
  MemoryConfig c;
  try {
    c.layers = j.value("layers", c.layers);
    c.top_k = j.value("top_k", c.top_k);
    c.gamma = j.value("gamma", c.gamma);
    c.history_scale = j.value("history_scale", c.history_scale);
    c.current_scale = j.value("current_scale", c.current_scale);
    c.current_span_only = j.value("current_span_only", c.current_span_only);
    c.replace_queries = j.value("replace_queries", c.replace_queries);
    c.published_quirks = j.value("published_quirks", c.published_quirks);
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": invalid memory config: " + e.what());
  }
  c.validate(where);
  return c;
}

void MemoryConfig::validate(const std::string& where) const {
  if (top_k < 0) throw Error(where + ": field 'top_k' must be >= 0");
  if (!(gamma >= 0)) throw Error(where + ": field 'gamma' must be >= 0");
  if (!std::isfinite(history_scale) || !std::isfinite(current_scale)) throw Error(where + ": the scales must be finite");
  for (int l : layers)
    if (l < 0) throw Error(where + ": memory layer " + std::to_string(l) + " is negative");
  if (published_quirks && !replace_queries)
    throw Error(where + ": field 'published_quirks' needs 'replace_queries' (they are the published code's use of the memory)");
}

namespace {

template <class T>
std::string text(const T& v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

std::string text(const std::vector<int>& v) {
  std::string s = "[";
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + std::to_string(v[i]);
  return s + "]";
}

std::string text(bool v) { return v ? "true" : "false"; }

// Each field with its name and value as text, in declaration order.
std::vector<std::pair<std::string, std::string>> fields(const MemoryConfig& c) {
  return {{"layers", text(c.layers)},
          {"top_k", text(c.top_k)},
          {"gamma", text(c.gamma)},
          {"history_scale", text(c.history_scale)},
          {"current_scale", text(c.current_scale)},
          {"current_span_only", text(c.current_span_only)},
          {"replace_queries", text(c.replace_queries)},
          {"published_quirks", text(c.published_quirks)}};
}

}  // namespace

std::string MemoryConfig::describe() const {
  std::string s;
  for (const auto& [name, value] : fields(*this)) s += (s.empty() ? "" : ", ") + name + " " + value;
  return s;
}

std::string first_difference(const MemoryConfig& a, const MemoryConfig& b) {
  if (a == b) return {};
  const auto fa = fields(a), fb = fields(b);
  for (std::size_t i = 0; i < fa.size(); ++i)
    if (fa[i].second != fb[i].second) return fa[i].first + ": " + fa[i].second + " against " + fb[i].second;
  return "a value below the printed precision";
}

void MemoryOverrides::apply(MemoryConfig& c) const {
  if (layers) c.layers = *layers;
  if (top_k) c.top_k = *top_k;
  if (gamma) c.gamma = *gamma;
  if (history_scale) c.history_scale = *history_scale;
  if (current_scale) c.current_scale = *current_scale;
  if (current_span_only) c.current_span_only = *current_span_only;
  if (replace_queries) c.replace_queries = *replace_queries;
  if (published_quirks) c.published_quirks = *published_quirks;
}

MemoryConfig MemoryConfig::published_code_for(int num_layers) {
  MemoryConfig c = published_code();
  std::erase_if(c.layers, [&](int l) { return l >= num_layers; });
  if (c.layers.empty() && num_layers > 0) c.layers = {0};
  return c;
}

MemoryConfig MemoryConfig::published_code() {
  MemoryConfig c;
  c.layers = {7, 13, 19, 25, 31};
  c.gamma = 0.3;
  c.history_scale = 0.1f;
  c.current_scale = 0.1f;
  c.current_span_only = true;
  c.replace_queries = true;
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

void CrossStepBank::check_next(const IntraStepMemory& entry) const {
  if (!entries_.empty() && entry.step <= entries_.back().step)
    throw Error("cross-step bank: step " + std::to_string(entry.step) + " appended after step " +
                std::to_string(entries_.back().step) + " (steps must increase)");
}

void CrossStepBank::append(IntraStepMemory entry) {
  check_next(entry);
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

const IntraStepMemory* CrossStepBank::find_step(int step) const {
  // Steps increase along the bank.
  auto it = std::lower_bound(entries_.begin(), entries_.end(), step, [](const IntraStepMemory& e, int s) { return e.step < s; });
  return it != entries_.end() && it->step == step ? &*it : nullptr;
}

FusionPlan plan_fusion(const IntraStepMemory& current, const CrossStepBank& bank, const MemoryConfig& config, FusionTrace* trace) {
  FusionPlan plan;
  if (trace) trace->per_layer.assign(current.layers.size(), {});
  bool any = false;
  for (std::size_t li = 0; li < current.layers.size(); ++li) {
    const LayerKv& cur = current.layers[li];
    struct Candidate {
      int step;
      double sim;
    };
    std::vector<Candidate> candidates;
    for (const auto& past : bank.entries()) {
      if (past.step >= current.step) continue;  // only the past
      const LayerKv* kv = past.find(cur.layer);
      if (!kv) throw Error("cross-step bank: step " + std::to_string(past.step) + " has no entry for layer " + std::to_string(cur.layer));
      const double sim = cosine_similarity(cur.k, kv->k);  // names both shapes when the keys differ
      if (kv->v.rows() != cur.v.rows() || kv->v.cols() != cur.v.cols())
        throw Error("cross-step bank: step " + std::to_string(past.step) + " layer " + std::to_string(cur.layer) + " values have another shape");
      candidates.push_back({past.step, sim});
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
    auto& picks = plan.per_layer.emplace_back();
    for (std::size_t m = 0; m < candidates.size(); ++m) {
      picks.push_back({candidates[m].step, static_cast<float>(alpha[m]) * config.history_scale});
      if (trace) trace->per_layer[li].push_back({candidates[m].step, candidates[m].sim, alpha[m]});
    }
    any |= !candidates.empty();
  }
  // The current entry keeps factor 1 until history exists (the published code's 0.1 scaling).
  plan.current_factor = any ? config.current_scale : 1.0f;
  return plan;
}

bool has_entries_for(const CrossStepBank& bank, const FusionPlan& plan) {
  for (const auto& picks : plan.per_layer)
    for (const auto& p : picks)
      if (!bank.find_step(p.step)) return false;
  return true;
}

worldmodel::AttentionMemory apply_fusion(const IntraStepMemory& current, const CrossStepBank& bank, const FusionPlan& plan) {
  if (plan.per_layer.size() != current.layers.size())
    throw Error("fusion plan: " + std::to_string(plan.per_layer.size()) + " layers for a current entry of " +
                std::to_string(current.layers.size()));
  worldmodel::AttentionMemory out;
  for (std::size_t li = 0; li < current.layers.size(); ++li) {
    const LayerKv& cur = current.layers[li];
    const auto& picks = plan.per_layer[li];
    const Eigen::Index rows = cur.k.rows() * static_cast<Eigen::Index>(1 + picks.size());
    LayerKv fused{cur.layer, RowMatrix(rows, cur.k.cols()), RowMatrix(rows, cur.v.cols())};
    fused.k.topRows(cur.k.rows()) = cur.k * plan.current_factor;
    fused.v.topRows(cur.v.rows()) = cur.v * plan.current_factor;
    for (std::size_t m = 0; m < picks.size(); ++m) {
      const IntraStepMemory* past = bank.find_step(picks[m].step);
      const LayerKv* kv = past ? past->find(cur.layer) : nullptr;
      if (!kv) throw Error("fusion plan: step " + std::to_string(picks[m].step) + " layer " + std::to_string(cur.layer) + " is not in the bank");
      if (kv->k.rows() != cur.k.rows() || kv->k.cols() != cur.k.cols() || kv->v.rows() != cur.v.rows() || kv->v.cols() != cur.v.cols())
        throw Error("cross-step bank: step " + std::to_string(picks[m].step) + " layer " + std::to_string(cur.layer) + " has another shape");
      fused.k.middleRows(cur.k.rows() * static_cast<Eigen::Index>(m + 1), cur.k.rows()) = kv->k * picks[m].factor;
      fused.v.middleRows(cur.v.rows() * static_cast<Eigen::Index>(m + 1), cur.v.rows()) = kv->v * picks[m].factor;
    }
    out.layers.push_back(std::move(fused));
  }
  return out;
}

worldmodel::AttentionMemory fuse(const IntraStepMemory& current, const CrossStepBank& bank, const MemoryConfig& config,
                                 FusionTrace* trace) {
  return apply_fusion(current, bank, plan_fusion(current, bank, config, trace));
}

}  // namespace uniwm::memory
