#include "planner/local_components.h"

namespace uniwm::planner {

using namespace worldmodel;

std::vector<LayerKv> LocalBackbone::extract(std::span<const int> prompt, Segment span, std::span<const int> layers) {
  KvCache cache(transformer_.config(), static_cast<int>(prompt.size()));
  transformer_.forward(prompt, cache, nullptr, true);
  return transformer_.span_kv(cache, layers, span.offset, span.offset + span.size);
}

std::vector<int> LocalBackbone::generate(std::span<const int> prompt, Role role, const SamplingParams& sampling,
                                         const AttentionMemory* memory) {
  const int extra = role == Role::Action ? vocab_.actions().dims() + 1 : image_tokens_ + 3;
  KvCache cache(transformer_.config(), static_cast<int>(prompt.size()) + extra);
  Sampler sampler(sampling);
  if (role == Role::Action) return worldmodel::generate(transformer_, cache, prompt, ActionConstraint(vocab_), sampler, memory);
  return worldmodel::generate(transformer_, cache, prompt, ImageConstraint(vocab_, image_tokens_), sampler, memory);
}

}  // namespace uniwm::planner
