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

RemoteBackbone::RemoteBackbone(Participant& p, int kv_heads, CallOptions o)
    : client_(p, kBackboneService), kv_heads_(kv_heads), options_(o) {}

std::vector<LayerKv> RemoteBackbone::extract(std::span<const int> prompt, Segment span, std::span<const int> layers) {
  uniwm::msg::BackboneRequest rq;
  rq.request_id(client_.next_request_id());
  rq.op(uniwm::msg::BACKBONE_EXTRACT);
  rq.prompt(std::vector<int32_t>(prompt.begin(), prompt.end()));
  rq.span_offset(span.offset);
  rq.span_size(span.size);
  rq.layers(std::vector<int32_t>(layers.begin(), layers.end()));
  auto r = client_.call(rq, {}, options_);
  check(r.reply, "backbone");
  if (r.kv.size() != layers.size())
    throw Error("backbone returned K/V of " + std::to_string(r.kv.size()) + " layers, " + std::to_string(layers.size()) + " requested");
  return std::move(r.kv);
}

std::vector<int> RemoteBackbone::generate(std::span<const int> prompt, planner::Role role, const SamplingParams& sampling,
                                          const AttentionMemory* memory) {
  uniwm::msg::BackboneRequest rq;
  rq.request_id(client_.next_request_id());
  rq.op(role == planner::Role::Action ? uniwm::msg::BACKBONE_GENERATE_ACTION : uniwm::msg::BACKBONE_GENERATE_IMAGE);
  rq.prompt(std::vector<int32_t>(prompt.begin(), prompt.end()));
  rq.sampling(to_msg(sampling));
  std::vector<uniwm::msg::KvBlock> blocks;
  if (memory) {
    blocks = to_blocks(memory->layers, {rq.request_id(), 0, 0, 0, kv_heads_});
    rq.kv_blocks(static_cast<uint32_t>(memory->layers.size()));
    rq.query_begin(memory->query_begin);
    rq.query_end(memory->query_end);
  }
  auto r = client_.call(rq, blocks, options_);
  check(r.reply, "backbone");
  return {r.reply.tokens().begin(), r.reply.tokens().end()};
}

RemoteMemoryStore::RemoteMemoryStore(Participant& p, int kv_heads, CallOptions o)
    : client_(p, kMemoryService), kv_heads_(kv_heads), options_(o) {}

MemoryClient::Response RemoteMemoryStore::call(std::uint8_t op, std::uint64_t episode, int step, const std::vector<LayerKv>& kv) {
  uniwm::msg::MemoryRequest rq;
  rq.request_id(client_.next_request_id());
  rq.op(op);
  rq.episode(episode);
  rq.step(step);
  rq.kv_blocks(static_cast<uint32_t>(kv.size()));
  auto r = client_.call(rq, to_blocks(kv, {rq.request_id(), episode, step, 0, kv_heads_}), options_);
  check(r.reply, "memory store");
  return r;
}

void RemoteMemoryStore::reset(std::uint64_t episode) { call(uniwm::msg::MEMORY_RESET, episode, 0, {}); }

AttentionMemory RemoteMemoryStore::fuse(std::uint64_t episode, const memory::IntraStepMemory& current) {
  auto r = call(uniwm::msg::MEMORY_FUSE, episode, current.step, current.layers);
  AttentionMemory m;
  m.layers = std::move(r.kv);
  return m;
}

void RemoteMemoryStore::append(std::uint64_t episode, const memory::IntraStepMemory& entry) {
  call(uniwm::msg::MEMORY_APPEND, episode, entry.step, entry.layers);
}

std::uint32_t RemoteMemoryStore::entries(std::uint64_t episode) {
  return call(uniwm::msg::MEMORY_STATS, episode, 0, {}).reply.entries();
}

RemoteImageTokenizer::RemoteImageTokenizer(Participant& p, std::shared_ptr<const ImageTokenizer> local, CallOptions o)
    : local_(std::move(local)), client_(p, kTokenizerService), options_(o) {}

std::vector<int> RemoteImageTokenizer::encode(const cv::Mat& image) const {
  check_bgr_image(image, "image to encode");
  uniwm::msg::TokenizerRequest rq;
  rq.request_id(client_.next_request_id());
  rq.op(uniwm::msg::TOKENIZER_ENCODE_IMAGE);
  rq.image(to_image_msg(image));
  auto r = client_.call(rq, {}, options_);
  check(r.reply, "tokenizer");
  if (static_cast<int>(r.reply.ids().size()) != tokens_per_image())
    throw Error("tokenizer (" + r.reply.server() + ") returned " + std::to_string(r.reply.ids().size()) + " codes, the model expects " +
                std::to_string(tokens_per_image()));
  return {r.reply.ids().begin(), r.reply.ids().end()};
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
