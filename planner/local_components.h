#pragma once
// In-process implementations of the rollout's interfaces.
#include <map>

#include "planner/interfaces.h"
#include "worldmodel/transformer.h"

namespace uniwm::planner {

class LocalBackbone final : public Backbone {
 public:
  LocalBackbone(const worldmodel::Model& model, const worldmodel::Vocabulary& vocab, int image_tokens)
      : transformer_(model), vocab_(vocab), image_tokens_(image_tokens) {}
  std::vector<worldmodel::LayerKv> extract(std::span<const int> prompt, worldmodel::Segment span,
                                           std::span<const int> layers) override;
  std::vector<int> generate(std::span<const int> prompt, Role role, const worldmodel::DecodingSettings& decoding,
                            const worldmodel::AttentionMemory* memory) override;

 private:
  worldmodel::Transformer transformer_;
  const worldmodel::Vocabulary& vocab_;
  int image_tokens_;
};

// The separate planner + world-model pair behind one Backbone: actions from one model, imagined
// views from the other. Memory K/V would come from the planner and mean nothing to the world
// model, so the pair runs without memory.
class PairBackbone final : public Backbone {
 public:
  PairBackbone(Backbone& planner, Backbone& world) : planner_(planner), world_(world) {}
  std::vector<worldmodel::LayerKv> extract(std::span<const int> prompt, worldmodel::Segment span,
                                           std::span<const int> layers) override;
  std::vector<int> generate(std::span<const int> prompt, Role role, const worldmodel::DecodingSettings& decoding,
                            const worldmodel::AttentionMemory* memory) override;

 private:
  Backbone& planner_;
  Backbone& world_;
};

class LocalMemoryStore final : public MemoryStore {
 public:
  explicit LocalMemoryStore(memory::MemoryConfig config) : config_(std::move(config)) {}
  void reset(std::uint64_t episode) override { banks_[episode].reset(); }
  worldmodel::AttentionMemory fuse(std::uint64_t episode, const memory::IntraStepMemory& current) override {
    return memory::fuse(current, banks_[episode], config_);
  }
  void append(std::uint64_t episode, const memory::IntraStepMemory& entry) override { banks_[episode].append(entry); }

 private:
  memory::MemoryConfig config_;
  std::map<std::uint64_t, memory::CrossStepBank> banks_;
};

}  // namespace uniwm::planner
