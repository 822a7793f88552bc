#include "planner/local_components.h"

#include "worldmodel/error.h"
#include "worldmodel/official_prompt.h"

namespace uniwm::planner {

using namespace worldmodel;

std::vector<LayerKv> LocalBackbone::extract(std::span<const int> prompt, Segment span, std::span<const int> layers,
                                            bool published_quirks) {
  // The published code's initialisation pass: its memory layers already compute their own way,
  // with no memory to attend to yet.
  AttentionMemory marks;
  marks.published_quirks = published_quirks;
  marks.replace_queries = true;
  for (int l : layers) marks.layers.push_back({l, RowMatrix(0, transformer_.config().kv_dim()), RowMatrix(0, transformer_.config().kv_dim())});
  const AttentionMemory* memory = published_quirks ? &marks : nullptr;
  const auto lease = prefixes_.acquire(handle_, transformer_.config(), prompt, memory, static_cast<int>(prompt.size()));
  transformer_.forward(prompt.subspan(static_cast<std::size_t>(lease.reused())), lease.cache(), memory, true);
  prefixes_.keep(lease, prompt, memory);
  return transformer_.span_kv(lease.cache(), layers, span.offset, span.offset + span.size, published_quirks);
}

int LocalBackbone::max_new_tokens(Role role) const {
  if (role == Role::Action) return official_ ? official::kActionMaxNewTokens : vocab_.actions().dims();
  return official_ ? image_tokens_ + official::kViewExtraTokens : image_tokens_ + 2;
}

std::vector<int> LocalBackbone::generate(std::span<const int> prompt, Role role, const DecodingSettings& decoding,
                                         const AttentionMemory* memory) {
  const int max_new = max_new_tokens(role);
  // generate() also runs the last token, so that the cache could continue the sequence.
  const auto lease = prefixes_.acquire(handle_, transformer_.config(), prompt, memory, static_cast<int>(prompt.size()) + max_new + 1);
  const auto out = generate_after(prompt.subspan(static_cast<std::size_t>(lease.reused())), lease.cache(), role, decoding, memory, max_new);
  prefixes_.keep(lease, prompt, memory);
  return out;
}

std::vector<int> LocalBackbone::generate_after(std::span<const int> rest, KvCache& cache, Role role, const DecodingSettings& decoding,
                                               const AttentionMemory* memory, int max_new) {
  Sampler sampler(decoding.sampling);
  if (official_) {
    // Both substeps as the official code runs them: interleaved text and image generation; the
    // action ends at <reserved08706> or </s> (train.py's stopping criteria), the view at </s>
    // or after its image.
    const bool view = role == Role::Image;
    if (view && decoding.codes != CodeChoice::Mode)
      throw Error("image code choice " + to_string(decoding.codes) + ": the official template's interleaved generation decodes codes by mode only");
    const std::vector<int> stops = view ? std::vector<int>{vocab_.eos()} : std::vector<int>{vocab_.end_of_turn(), vocab_.eos()};
    return worldmodel::generate(transformer_, cache, rest, InterleavedConstraint(vocab_, image_tokens_, max_new, stops, view), sampler,
                                memory, max_new);
  }
  if (role == Role::Action)
    return worldmodel::generate(transformer_, cache, rest, ActionConstraint(vocab_, decoding.stop_threshold, decoding.bins), sampler, memory);
  return worldmodel::generate(transformer_, cache, rest, ImageConstraint(vocab_, image_tokens_, decoding.codes, codebook_), sampler, memory);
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
