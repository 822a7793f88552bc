#pragma once
// In-process implementations of the rollout's interfaces.
#include <map>

#include "planner/interfaces.h"
#include "planner/model_bundle.h"
#include "worldmodel/prefix_cache.h"
#include "worldmodel/prompt.h"
#include "worldmodel/transformer.h"

namespace uniwm::planner {

class LocalBackbone final : public Backbone {
 public:
  LocalBackbone(const worldmodel::Model& model, const worldmodel::Vocabulary& vocab, int image_tokens)
      : transformer_(model), vocab_(vocab), image_tokens_(image_tokens) {}
  // A model folder's backbone: its model, vocabulary, image length, prompt template, adapter.
  explicit LocalBackbone(const ModelBundle& b)
      : LocalBackbone(*b.model, b.vocab, b.images->tokens_per_image(), b.prompt_template, b.lora ? &*b.lora : nullptr,
                      &b.images->codebook()) {}
  // With the model's prompt template (the official one decodes actions as free text, as the
  // official code does), an unmerged LoRA adapter when given, and the image tokenizer's
  // codebook (for the nearest_mean image code choice).
  LocalBackbone(const worldmodel::Model& model, const worldmodel::Vocabulary& vocab, int image_tokens,
                worldmodel::PromptTemplate prompt_template, const worldmodel::LoraAdapters* lora,
                const worldmodel::Codebook* codebook = nullptr)
      : transformer_(lora ? worldmodel::Transformer(model, *lora) : worldmodel::Transformer(model)),
        vocab_(vocab),
        image_tokens_(image_tokens),
        official_(prompt_template == worldmodel::PromptTemplate::Official),
        codebook_(codebook) {}
  std::vector<worldmodel::LayerKv> extract(std::span<const int> prompt, worldmodel::Segment span, std::span<const int> layers,
                                           bool published_quirks) override;
  std::vector<int> generate(std::span<const int> prompt, Role role, const worldmodel::DecodingSettings& decoding,
                            const worldmodel::AttentionMemory* memory) override;
  void use_prefix_handle(std::uint64_t handle) override { handle_ = handle; }
  void release_prefix_handle(std::uint64_t handle) override { prefixes_.release(handle); }
  // The most tokens a role's output may have.
  int max_new_tokens(Role role) const;
  // Prompt positions the last call took from the prefix cache instead of computing them.
  int last_reused_tokens() const { return prefixes_.last_reused(); }

 private:
  worldmodel::Transformer transformer_;
  const worldmodel::Vocabulary& vocab_;
  int image_tokens_;
  bool official_ = false;
  const worldmodel::Codebook* codebook_ = nullptr;
  // Runs what follows the reused prefix (already in `cache`) and decodes the role's output.
  std::vector<int> generate_after(std::span<const int> rest, worldmodel::KvCache& cache, Role role, const worldmodel::DecodingSettings& decoding,
                                  const worldmodel::AttentionMemory* memory, int max_new);
  std::uint64_t handle_ = worldmodel::kNoPrefixHandle;
  worldmodel::PrefixCache prefixes_;
};

// The separate planner + world-model pair behind one Backbone: actions from one model, imagined
// views from the other. Memory K/V would come from the planner and mean nothing to the world
// model, so the pair runs without memory.
class PairBackbone final : public Backbone {
 public:
  PairBackbone(Backbone& planner, Backbone& world) : planner_(planner), world_(world) {}
  std::vector<worldmodel::LayerKv> extract(std::span<const int> prompt, worldmodel::Segment span, std::span<const int> layers,
                                           bool published_quirks) override;
  std::vector<int> generate(std::span<const int> prompt, Role role, const worldmodel::DecodingSettings& decoding,
                            const worldmodel::AttentionMemory* memory) override;
  void use_prefix_handle(std::uint64_t handle) override {
    planner_.use_prefix_handle(handle);
    world_.use_prefix_handle(handle);
  }
  void release_prefix_handle(std::uint64_t handle) override {
    planner_.release_prefix_handle(handle);
    world_.release_prefix_handle(handle);
  }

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
