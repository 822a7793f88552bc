#pragma once
// The paper's hierarchical memory (Eq. 7-11): the intra-step bank holds the K/V of the current
// observation's span at the memory layers; the cross-step bank keeps past intra-step banks with
// their step index; fusion selects, per layer, the top-k past entries by cosine similarity of
// flattened keys, weights them by a softmax of -gamma (t - t_m), and concatenates them after
// the current entry. The result is what memory-augmented attention attends to.
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <vector>

#include "worldmodel/kv_cache.h"

namespace uniwm::memory {

using worldmodel::LayerKv;
using worldmodel::RowMatrix;

struct MemoryConfig {
  std::vector<int> layers;  // empty: spread_layers(num_layers, 5) for the model at hand
  int top_k = 3;
  double gamma = 0.2;
  // The published code's 0.1 scaling: history weights times history_scale, and the current
  // entry times current_scale once history exists. The paper: both 1.
  float history_scale = 1.0f;
  float current_scale = 1.0f;
  // Restrict memory attention to the queries of the current-observation span (published code).
  bool current_span_only = false;
  // How the span's queries use the fused memory. false (the paper): its K/V join the keys the
  // queries attend to. true (the published code, memory_bank.py): the queries' attention over
  // the fused memory alone replaces the queries themselves, then the normal attention runs.
  bool replace_queries = false;
  // With replace_queries: memory_bank.py's arithmetic as it is, quirks included (queries and
  // memory keys without q/k norm, K/V appended twice to the cache); see
  // worldmodel::AttentionMemory::published_quirks. For running models trained by the official
  // code exactly as it ran them; off in published_code(), which follows its evident intent.
  bool published_quirks = false;

  nlohmann::json to_json() const;
  static MemoryConfig from_json(const nlohmann::json& j, const std::string& where);
  static MemoryConfig published_code();  // layers {7, 13, 19, 25, 31}, gamma 0.3, 0.1 scaling
  // The same for a model of num_layers: its layers among those; layer 0 when none is (not the
  // last: a replaced query changes later tokens only through the layers above it).
  static MemoryConfig published_code_for(int num_layers);
  void validate(const std::string& where) const;  // throws naming the field
  bool operator==(const MemoryConfig&) const = default;
  std::string describe() const;  // "layers [0, 7], top_k 3, gamma 0.2, ..." for logs
};

// The first field in which two configs differ, with both values ("top_k: 3 against 1"); empty
// when they are equal.
std::string first_difference(const MemoryConfig& a, const MemoryConfig& b);

// Values set on a command line that replace a model folder's memory settings.
struct MemoryOverrides {
  std::optional<std::vector<int>> layers;
  std::optional<int> top_k;
  std::optional<double> gamma;
  std::optional<float> history_scale, current_scale;
  std::optional<bool> current_span_only, replace_queries, published_quirks;
  void apply(MemoryConfig& config) const;
};

// `count` layers spread over the depth: floor(i (L - 1) / (count - 1)); {0, 7, 15, 23, 31} for 32.
std::vector<int> spread_layers(int num_layers, int count);

struct IntraStepMemory {
  int step = 0;
  std::vector<LayerKv> layers;  // one per memory layer, [span tokens, kv_dim]
  const LayerKv* find(int layer) const;
};

class CrossStepBank {
 public:
  // Steps must increase within an episode; throws uniwm::Error naming both steps otherwise.
  void check_next(const IntraStepMemory& entry) const;
  void append(IntraStepMemory entry);
  void reset() { entries_.clear(); }
  const std::vector<IntraStepMemory>& entries() const { return entries_; }
  std::size_t size() const { return entries_.size(); }
  const IntraStepMemory* find_step(int step) const;

 private:
  std::vector<IntraStepMemory> entries_;
};

// Which past steps each layer selected, with their similarity and weight (for logs and tests).
struct FusionTrace {
  struct Pick {
    int step;
    double similarity;
    double weight;
  };
  std::vector<std::vector<Pick>> per_layer;  // same order as current.layers
};

double cosine_similarity(const RowMatrix& a, const RowMatrix& b);  // of the flattened matrices

// What fusion decided: per layer of `current`, the past steps selected and the factor each one's
// K/V is multiplied by (alpha times history_scale); the current entry's factor. Applying a plan
// to the same entries gives the same bits wherever it runs (a remote store can send the plan to a
// client that holds the entries instead of the fused tensors).
struct FusionPlan {
  struct Pick {
    int step;
    float factor;
  };
  float current_factor = 1.0f;
  std::vector<std::vector<Pick>> per_layer;
};

FusionPlan plan_fusion(const IntraStepMemory& current, const CrossStepBank& bank, const MemoryConfig& config,
                       FusionTrace* trace = nullptr);
// Throws uniwm::Error naming the step and layer when `bank` lacks an entry the plan picks.
worldmodel::AttentionMemory apply_fusion(const IntraStepMemory& current, const CrossStepBank& bank, const FusionPlan& plan);
// Whether `bank` holds every entry the plan picks.
bool has_entries_for(const CrossStepBank& bank, const FusionPlan& plan);

// Fused memory for step `current.step`. With an empty bank, the current entry alone.
worldmodel::AttentionMemory fuse(const IntraStepMemory& current, const CrossStepBank& bank, const MemoryConfig& config,
                                 FusionTrace* trace = nullptr);

}  // namespace uniwm::memory
