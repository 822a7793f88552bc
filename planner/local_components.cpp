#include "planner/local_components.h"

#include "worldmodel/error.h"
#include "worldmodel/official_prompt.h"

namespace uniwm::planner {

using namespace worldmodel;

std::vector<LayerKv> LocalBackbone::extract(std::span<const int> prompt, Segment span, std::span<const int> layers,
                                            bool published_quirks) {
  KvCache cache(transformer_.config(), static_cast<int>(prompt.size()));
  // The published code's initialisation pass: its memory layers already compute their own way,
  // with no memory to attend to yet.
  AttentionMemory marks;
  marks.published_quirks = published_quirks;
  marks.replace_queries = true;
  for (int l : layers) marks.layers.push_back({l, RowMatrix(0, transformer_.config().kv_dim()), RowMatrix(0, transformer_.config().kv_dim())});
  transformer_.forward(prompt, cache, published_quirks ? &marks : nullptr, true);
  return transformer_.span_kv(cache, layers, span.offset, span.offset + span.size, published_quirks);
}

std::vector<int> LocalBackbone::generate(std::span<const int> prompt, Role role, const DecodingSettings& decoding,
                                         const AttentionMemory* memory) {
  const int action_tokens = official_ ? official::kActionMaxNewTokens : vocab_.actions().dims();
  const int extra = role == Role::Action ? action_tokens + 1 : image_tokens_ + 3;
  KvCache cache(transformer_.config(), static_cast<int>(prompt.size()) + extra);
  Sampler sampler(decoding.sampling);
  if (role == Role::Action && official_)
    return worldmodel::generate(transformer_, cache, prompt, FreeConstraint(action_tokens, {vocab_.end_of_turn(), vocab_.eos()}), sampler,
                                memory);
  if (role == Role::Action)
    return worldmodel::generate(transformer_, cache, prompt, ActionConstraint(vocab_, decoding.stop_threshold, decoding.bins), sampler, memory);
  return worldmodel::generate(transformer_, cache, prompt, ImageConstraint(vocab_, image_tokens_), sampler, memory);
}

std::vector<LayerKv> PairBackbone::extract(std::span<const int>, Segment, std::span<const int>, bool) {
  throw Error("the separate planner + world-model pair runs without memory (its K/V would belong to one model only)");
}

std::vector<int> PairBackbone::generate(std::span<const int> prompt, Role role, const DecodingSettings& decoding,
                                        const AttentionMemory* memory) {
  if (memory) throw Error("the separate planner + world-model pair runs without memory");
  return (role == Role::Action ? planner_ : world_).generate(prompt, role, decoding, nullptr);
}

}  // namespace uniwm::planner
