#include "components/backbone/backbone_service.h"

#include <algorithm>
#include <functional>

#include "components/common/conversions.h"
#include "worldmodel/error.h"

namespace uniwm::components {

using namespace worldmodel;

namespace {

// Fused memory names extracts of the last top_k + 1 steps or so; a long history is never needed.
constexpr std::size_t kMaxExtracts = 256;

std::size_t bytes_of(const std::vector<LayerKv>& layers) {
  std::size_t n = 0;
  for (const auto& l : layers) n += sizeof(float) * static_cast<std::size_t>(l.k.size() + l.v.size());
  return n;
}

}  // namespace

BackboneService::BackboneService(const planner::ModelBundle& b, std::size_t cache_bytes)
    : bundle_(b), backbone_(b), cache_bytes_(cache_bytes) {}

void BackboneService::trim_caches() {
  // Oldest first; the memory cache only serves the request right after the one that brought it.
  while (memories_.size() > 2) memories_.pop_back();
  std::size_t total = 0;
  for (const auto& m : memories_) total += bytes_of(m.second.layers);
  for (const auto& e : extracted_) total += bytes_of(e.second);
  while ((total > cache_bytes_ || extracted_.size() > kMaxExtracts) && extracted_.size() > 1) {
    total -= bytes_of(extracted_.back().second);
    extracted_.pop_back();
  }
  while (total > cache_bytes_ && memories_.size() > 1) {
    total -= bytes_of(memories_.back().second.layers);
    memories_.pop_back();
  }
}

BackboneServer::Answer BackboneService::handle(const uniwm::msg::BackboneRequest& rq, std::vector<LayerKv>&& memory) {
  const ModelConfig& cfg = bundle_.model->config();
  const auto& prompt = rq.prompt();
  if (prompt.empty()) throw Error("backbone request: field 'prompt' is empty");
  for (std::size_t i = 0; i < prompt.size(); ++i)
    if (prompt[i] < 0 || prompt[i] >= cfg.vocab_size)
      throw Error("backbone request: prompt token " + std::to_string(prompt[i]) + " at position " + std::to_string(i) +
                  " is outside the vocabulary of " + std::to_string(cfg.vocab_size));
  const int room = backbone_.max_new_tokens(rq.op() == uniwm::msg::BACKBONE_GENERATE_IMAGE ? planner::Role::Image : planner::Role::Action) + 1;
  cfg.check_positions(static_cast<int>(prompt.size()) + room,
                      "backbone request: a prompt of " + std::to_string(prompt.size()) + " tokens and its answer");
  BackboneServer::Answer a;
  // The prefix cache's key: the client's handle, made distinct per client (0 stays none).
  backbone_.use_prefix_handle(rq.prefix_handle() == 0 ? 0 : (std::hash<std::string>{}(rq.client()) * 0x9E3779B97F4A7C15ull) ^ rq.prefix_handle());
  if (rq.op() == uniwm::msg::BACKBONE_EXTRACT) {
    if (rq.span_offset() < 0 || rq.span_size() <= 0 || rq.span_size() > static_cast<int>(prompt.size()) - rq.span_offset())
      throw Error("backbone request: span [" + std::to_string(rq.span_offset()) + ", +" + std::to_string(rq.span_size()) +
                  ") is not inside the prompt of " + std::to_string(prompt.size()) + " tokens");
    if (rq.layers().empty()) throw Error("backbone request: field 'layers' is empty");
    for (int l : rq.layers())
      if (l < 0 || l >= cfg.num_hidden_layers)
        throw Error("backbone request: layer " + std::to_string(l) + " outside the model's " + std::to_string(cfg.num_hidden_layers));
    const std::vector<int> layers(rq.layers().begin(), rq.layers().end());
    const auto kv = backbone_.extract(std::vector<int>(prompt.begin(), prompt.end()), Segment{rq.span_offset(), rq.span_size()}, layers,
                                      rq.published_quirks());
    a.blocks = to_blocks(kv, {rq.request_id(), rq.episode(), rq.step(), rq.span_offset(), cfg.num_key_value_heads});
    a.reply.reused_tokens(static_cast<std::uint32_t>(backbone_.last_reused_tokens()));
    extracted_.emplace_front(rq.request_id(), kv);
    trim_caches();
    return a;
  }
  if (rq.op() != uniwm::msg::BACKBONE_GENERATE_ACTION && rq.op() != uniwm::msg::BACKBONE_GENERATE_IMAGE)
    throw Error("backbone request: unknown op " + std::to_string(rq.op()));
  DecodingSettings decoding;
  try {
    decoding = from_msg(rq.decoding());
  } catch (const Error& e) {
    throw Error(std::string("backbone request: ") + e.what());
  }
  AttentionMemory mem;
  for (auto& l : memory) {
    if (l.layer < 0 || l.layer >= cfg.num_hidden_layers)
      throw Error("backbone request: memory layer " + std::to_string(l.layer) + " outside the model");
    if (l.k.cols() != cfg.kv_dim())
      throw Error("backbone request: memory layer " + std::to_string(l.layer) + " has width " + std::to_string(l.k.cols()) +
                  ", the model's K/V width is " + std::to_string(cfg.kv_dim()));
    mem.layers.push_back(std::move(l));
  }
  mem.query_begin = rq.query_begin();
  mem.query_end = rq.query_end();
  mem.replace_queries = rq.replace_queries();
  mem.published_quirks = rq.published_quirks();
  if (mem.published_quirks && !mem.replace_queries)
    throw Error("backbone request: 'published_quirks' needs 'replace_queries' (they are the published code's use of the memory)");
  if (!mem.layers.empty()) {
    memories_.emplace_front(rq.request_id(), mem);
    trim_caches();
  } else if (!rq.memory_parts().empty()) {
    mem.layers = compose(rq).layers;
  } else if (rq.memory_ref() != 0) {
    auto it = std::find_if(memories_.begin(), memories_.end(), [&](const auto& m) { return m.first == rq.memory_ref(); });
    if (it == memories_.end())
      throw MissingReference("backbone request: memory_ref " + std::to_string(rq.memory_ref()) + " is not held by this backbone");
    mem.layers = it->second.layers;
  }
  const auto role = rq.op() == uniwm::msg::BACKBONE_GENERATE_ACTION ? planner::Role::Action : planner::Role::Image;
  const auto out = backbone_.generate(std::vector<int>(prompt.begin(), prompt.end()), role, decoding,
                                      mem.layers.empty() ? nullptr : &mem);
  a.reply.tokens(std::vector<int32_t>(out.begin(), out.end()));
  a.reply.reused_tokens(static_cast<std::uint32_t>(backbone_.last_reused_tokens()));
  return a;
}

AttentionMemory BackboneService::compose(const uniwm::msg::BackboneRequest& rq) const {
  // Each memory layer index holds one model layer's memory, so there are at most as many as layers
  // (a count past that is refused before anything is allocated for it).
  const int model_layers = bundle_.model->config().num_hidden_layers;
  if (rq.memory_layers() > static_cast<std::uint32_t>(model_layers))
    throw Error("backbone request: field 'memory_layers' is " + std::to_string(rq.memory_layers()) + ", the model has " +
                std::to_string(model_layers) + " layers");
  AttentionMemory mem;
  mem.layers.resize(rq.memory_layers());
  std::vector<int> blocks(rq.memory_layers(), 0);
  for (const auto& part : rq.memory_parts()) {
    if (part.layer_index() >= rq.memory_layers())
      throw Error("backbone request: memory part for layer index " + std::to_string(part.layer_index()) + " of " +
                  std::to_string(rq.memory_layers()) + " memory layers");
    auto it = std::find_if(extracted_.begin(), extracted_.end(), [&](const auto& e) { return e.first == part.origin(); });
    if (it == extracted_.end())
      throw MissingReference("backbone request: memory part names extract " + std::to_string(part.origin()) + ", not held by this backbone");
    const auto src = std::find_if(it->second.begin(), it->second.end(), [&](const LayerKv& l) { return l.layer == part.layer(); });
    if (src == it->second.end())
      throw Error("backbone request: extract " + std::to_string(part.origin()) + " has no layer " + std::to_string(part.layer()));
    LayerKv& dst = mem.layers[part.layer_index()];
    if (blocks[part.layer_index()]++ == 0) {
      dst.layer = part.layer();
      dst.k = src->k * part.factor();
      dst.v = src->v * part.factor();
      continue;
    }
    if (dst.layer != part.layer() || dst.k.cols() != src->k.cols())
      throw Error("backbone request: memory parts of layer index " + std::to_string(part.layer_index()) + " disagree on the layer");
    // The same float products the client's fusion computed, row block after row block.
    const Eigen::Index rows = dst.k.rows(), add = src->k.rows();
    dst.k.conservativeResize(rows + add, Eigen::NoChange);
    dst.v.conservativeResize(rows + add, Eigen::NoChange);
    dst.k.bottomRows(add) = src->k * part.factor();
    dst.v.bottomRows(add) = src->v * part.factor();
  }
  for (std::size_t i = 0; i < blocks.size(); ++i)
    if (blocks[i] == 0) throw Error("backbone request: memory layer index " + std::to_string(i) + " has no parts");
  return mem;
}

}  // namespace uniwm::components
