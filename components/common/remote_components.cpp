#include "components/common/remote_components.h"

#include "components/common/conversions.h"
#include "worldmodel/error.h"

namespace uniwm::components {

using namespace worldmodel;

namespace {

template <class Reply>
void check(const Reply& r, const std::string& service) {
  if (r.status() != uniwm::msg::STATUS_OK)
    throw Error(service + " (" + r.server() + ") answered status " + std::to_string(r.status()) + ": " + r.error());
}

}  // namespace

void put_memory_parts(uniwm::msg::BackboneRequest& rq, const AttentionMemory& memory, const MemoryComposition& parts) {
  rq.memory_layers(static_cast<uint32_t>(memory.layers.size()));
  for (std::size_t i = 0; i < parts.size(); ++i)
    for (const auto& part : parts[i]) {
      uniwm::msg::MemoryPart p;
      p.layer_index(static_cast<uint32_t>(i));
      p.layer(memory.layers[i].layer);
      p.origin(part.origin);
      p.factor(part.factor);
      rq.memory_parts().push_back(p);
    }
}

RemoteBackbone::RemoteBackbone(Participant& p, int kv_heads, KvProvenance* provenance, CallOptions o)
    : client_(p, kBackboneService), kv_heads_(kv_heads), provenance_(provenance), options_(o) {}

std::vector<LayerKv> RemoteBackbone::extract(std::span<const int> prompt, Segment span, std::span<const int> layers,
                                             bool published_quirks) {
  uniwm::msg::BackboneRequest rq;
  rq.request_id(client_.next_request_id());
  rq.op(uniwm::msg::BACKBONE_EXTRACT);
  rq.prompt(std::vector<int32_t>(prompt.begin(), prompt.end()));
  rq.span_offset(span.offset);
  rq.span_size(span.size);
  rq.layers(std::vector<int32_t>(layers.begin(), layers.end()));
  rq.published_quirks(published_quirks);
  rq.prefix_handle(prefix_handle_);
  auto r = client_.call(rq, {}, options_);
  check(r.reply, "backbone");
  note_reuse(r.reply);
  if (r.kv.size() != layers.size())
    throw Error("backbone returned K/V of " + std::to_string(r.kv.size()) + " layers, " + std::to_string(layers.size()) + " requested");
  if (provenance_) provenance_->extracted(rq.request_id(), r.kv);  // the backbone keeps them under this id
  return std::move(r.kv);
}

void RemoteBackbone::use_prefix_handle(std::uint64_t handle) {
  prefix_handle_ = handle;
  reuse_noted_for_.clear();
}

void RemoteBackbone::note_reuse(const uniwm::msg::BackboneReply& reply) {
  last_reused_tokens_ = static_cast<int>(reply.reused_tokens());
  // Said once per episode and server: a replacement starts without the episode's K/V, rebuilds
  // them by recomputing, and says so when it reuses them in turn.
  if (prefix_handle_ == 0 || last_reused_tokens_ == 0 || reply.server() == reuse_noted_for_) return;
  client_.event(reply.server() + " reuses the episode's prompt prefix (" + std::to_string(last_reused_tokens_) + " tokens)");
  reuse_noted_for_ = reply.server();
}

std::vector<int> RemoteBackbone::generate(std::span<const int> prompt, planner::Role role, const DecodingSettings& decoding,
                                          const AttentionMemory* memory) {
  // Cheapest first: a memory composed of K/V the backbone extracted goes as parts; the memory of
  // the previous request by its id; anything else (or after a restart of the backbone) in full.
  const MemoryComposition* parts = memory && provenance_ ? provenance_->composition_of(*memory) : nullptr;
  bool composed = parts != nullptr;
  if (composed)  // K/V extracted before the backbone was replaced is not held by the new one
    for (const auto& layer : *parts)
      for (const auto& part : layer) composed &= part.origin >= first_held_origin_;
  const bool repeat = memory && sent_memory_id_ != 0 && memory->query_begin == sent_memory_.query_begin &&
                      memory->query_end == sent_memory_.query_end &&
                      memory->replace_queries == sent_memory_.replace_queries &&
                      memory->published_quirks == sent_memory_.published_quirks && same_kv(memory->layers, sent_memory_.layers);
  enum class Send { Parts, Reference, Full };
  for (Send how = composed ? Send::Parts : repeat ? Send::Reference : Send::Full;;) {
    const bool as_parts = how == Send::Parts, by_reference = how == Send::Reference;
    uniwm::msg::BackboneRequest rq;
    rq.request_id(client_.next_request_id());
    rq.op(role == planner::Role::Action ? uniwm::msg::BACKBONE_GENERATE_ACTION : uniwm::msg::BACKBONE_GENERATE_IMAGE);
    rq.prompt(std::vector<int32_t>(prompt.begin(), prompt.end()));
    rq.decoding(to_msg(decoding));
    rq.prefix_handle(prefix_handle_);
    std::vector<uniwm::msg::KvBlock> blocks;
    if (memory) {
      if (as_parts) {
        put_memory_parts(rq, *memory, *parts);
      } else if (by_reference) {
        rq.memory_ref(sent_memory_id_);
      } else {
        blocks = to_blocks(memory->layers, {rq.request_id(), 0, 0, 0, kv_heads_});
        rq.kv_blocks(static_cast<uint32_t>(memory->layers.size()));
      }
      rq.query_begin(memory->query_begin);
      rq.query_end(memory->query_end);
      rq.replace_queries(memory->replace_queries);
      rq.published_quirks(memory->published_quirks);
    }
    auto r = client_.call(rq, blocks, options_);
    // A backbone that restarted since holds no memory of ours: send it in full.
    if ((as_parts || by_reference) && r.reply.status() == uniwm::msg::STATUS_MISSING_REFERENCE) {
      client_.event(r.reply.server() + " lacks the K/V referenced (a new backbone): sending the memory in full");
      if (as_parts) first_held_origin_ = rq.request_id();
      how = as_parts && repeat ? Send::Reference : Send::Full;
      continue;
    }
    check(r.reply, "backbone");
    note_reuse(r.reply);
    if (memory && !by_reference && !as_parts) {
      sent_memory_ = *memory;
      sent_memory_id_ = rq.request_id();
    }
    return {r.reply.tokens().begin(), r.reply.tokens().end()};
  }
}

RemoteMemoryStore::RemoteMemoryStore(Participant& p, int kv_heads, memory::MemoryConfig fusion, KvProvenance* provenance, CallOptions o)
    : client_(p, kMemoryService), kv_heads_(kv_heads), fusion_(std::move(fusion)), provenance_(provenance), options_(o) {}

MemoryClient::Response RemoteMemoryStore::call(std::uint8_t op, std::uint64_t episode, int step, const std::vector<LayerKv>& kv,
                                               bool want_kv, bool by_reference) {
  uniwm::msg::MemoryRequest rq;
  rq.request_id(client_.next_request_id());
  rq.op(op);
  rq.episode(episode);
  rq.step(step);
  rq.kv_blocks(static_cast<uint32_t>(kv.size()));
  rq.want_kv(want_kv);
  rq.by_reference(by_reference);
  auto r = client_.call(rq, to_blocks(kv, {rq.request_id(), episode, step, 0, kv_heads_}), options_);
  if (!(by_reference && r.reply.status() == uniwm::msg::STATUS_MISSING_REFERENCE)) check(r.reply, "memory store");
  // A store that fuses otherwise than this planner would silently change the trajectories.
  const bool answered = r.reply.status() == uniwm::msg::STATUS_OK;
  if (const std::string d = answered ? memory::first_difference(from_msg(r.reply.fusion()), fusion_) : ""; !d.empty())
    throw Error("memory store (" + r.reply.server() + ") fuses with other settings than this planner, " + d +
                " (the store's against the planner's; start both with the same model folder and memory options)");
  return r;
}

void RemoteMemoryStore::reset(std::uint64_t episode) {
  call(uniwm::msg::MEMORY_RESET, episode, 0, {});
  mirror_.reset();
  mirror_extracts_.clear();
  mirror_episode_ = episode;
  mirror_valid_ = true;
  fused_current_.reset();
}

AttentionMemory RemoteMemoryStore::fuse(std::uint64_t episode, const memory::IntraStepMemory& current) {
  const bool have_copy = mirror_valid_ && mirror_episode_ == episode;
  auto r = call(uniwm::msg::MEMORY_FUSE, episode, current.step, current.layers, !have_copy);
  fused_episode_ = episode;
  fused_current_ = current;
  AttentionMemory m;
  if (r.reply.kv_blocks() > 0) {
    m.layers = std::move(r.kv);
    return m;
  }
  memory::FusionPlan plan;
  plan.current_factor = r.reply.current_factor();
  plan.per_layer.resize(r.reply.fused_layers());
  if (plan.per_layer.size() != current.layers.size())
    throw Error("memory store (" + r.reply.server() + ") sent a fusion plan of " + std::to_string(plan.per_layer.size()) +
                " layers for a current entry of " + std::to_string(current.layers.size()));
  for (const auto& p : r.reply.picks()) {
    if (p.layer_index() >= plan.per_layer.size())
      throw Error("memory store (" + r.reply.server() + ") sent a fusion pick for layer index " + std::to_string(p.layer_index()));
    plan.per_layer[p.layer_index()].push_back({p.step(), p.factor()});
  }
  // Our copy must be the store's bank: same size and every picked step present; else ask for
  // the fused tensors.
  if (r.reply.entries() != mirror_.size() || !memory::has_entries_for(mirror_, plan)) {
    mirror_valid_ = false;
    client_.event("the store's bank differs from this client's copy: asking for the fused K/V");
    m.layers = call(uniwm::msg::MEMORY_FUSE, episode, current.step, current.layers, true).kv;
    return m;
  }
  m = memory::apply_fusion(current, mirror_, plan);
  note_composition(m, current, plan);
  return m;
}

void RemoteMemoryStore::note_composition(const AttentionMemory& fused, const memory::IntraStepMemory& current,
                                         const memory::FusionPlan& plan) {
  if (!provenance_) return;
  const auto origin = provenance_->extract_of(current.layers);
  if (!origin) return;
  MemoryComposition parts;
  for (const auto& picks : plan.per_layer) {
    auto& layer = parts.emplace_back();
    layer.push_back({*origin, plan.current_factor});
    for (const auto& p : picks) {
      const auto it = mirror_extracts_.find(p.step);
      if (it == mirror_extracts_.end()) return;  // a past entry of unknown origin: the memory goes in full
      layer.push_back({it->second, p.factor});
    }
  }
  provenance_->composed(fused, std::move(parts));
}

void RemoteMemoryStore::append(std::uint64_t episode, const memory::IntraStepMemory& entry) {
  const bool fused_this = fused_current_ && fused_episode_ == episode && fused_current_->step == entry.step &&
                          same_kv(fused_current_->layers, entry.layers);
  bool done = false;
  if (fused_this) {  // the store holds this entry from the fuse request
    done = call(uniwm::msg::MEMORY_APPEND, episode, entry.step, {}, false, true).reply.status() == uniwm::msg::STATUS_OK;
  }
  if (!done) {
    if (fused_this) client_.event("the store lacks the entry of its last fuse (a restart): sending it in full");
    call(uniwm::msg::MEMORY_APPEND, episode, entry.step, entry.layers);
  }
  fused_current_.reset();
  if (mirror_valid_ && mirror_episode_ == episode) {
    try {
      mirror_.append(entry);
      if (const auto origin = provenance_ ? provenance_->extract_of(entry.layers) : std::nullopt) mirror_extracts_[entry.step] = *origin;
    } catch (const Error&) {
      mirror_valid_ = false;  // out of order for our copy: fall back to fused tensors
    }
  }
}

std::uint32_t RemoteMemoryStore::entries(std::uint64_t episode) {
  return call(uniwm::msg::MEMORY_STATS, episode, 0, {}).reply.entries();
}

RemoteImageTokenizer::RemoteImageTokenizer(Participant& p, std::shared_ptr<const ImageTokenizer> local, CallOptions o)
    : local_(std::move(local)), client_(p, kTokenizerService), options_(o) {}

std::vector<int> RemoteImageTokenizer::image_codes(uniwm::msg::TokenizerRequest& rq) const {
  rq.request_id(client_.next_request_id());
  auto r = client_.call(rq, {}, options_);
  check(r.reply, "tokenizer");
  if (static_cast<int>(r.reply.ids().size()) != tokens_per_image())
    throw Error("tokenizer (" + r.reply.server() + ") returned " + std::to_string(r.reply.ids().size()) + " codes, the model expects " +
                std::to_string(tokens_per_image()));
  return {r.reply.ids().begin(), r.reply.ids().end()};
}

std::vector<int> RemoteImageTokenizer::encode(const cv::Mat& image) const {
  check_bgr_image(image, "image to encode");
  uniwm::msg::TokenizerRequest rq;
  rq.op(uniwm::msg::TOKENIZER_ENCODE_IMAGE);
  rq.image(to_image_msg(image));
  return image_codes(rq);
}

std::vector<int> RemoteImageTokenizer::reencode(std::span<const int> ids) const {
  uniwm::msg::TokenizerRequest rq;
  rq.op(uniwm::msg::TOKENIZER_REENCODE_IMAGE);
  rq.ids(std::vector<int32_t>(ids.begin(), ids.end()));
  return image_codes(rq);
}

cv::Mat RemoteImageTokenizer::decode(std::span<const int> ids) const {
  uniwm::msg::TokenizerRequest rq;
  rq.request_id(client_.next_request_id());
  rq.op(uniwm::msg::TOKENIZER_DECODE_IMAGE);
  rq.ids(std::vector<int32_t>(ids.begin(), ids.end()));
  auto r = client_.call(rq, {}, options_);
  check(r.reply, "tokenizer");
  return from_image_msg(r.reply.image());
}

}  // namespace uniwm::components
