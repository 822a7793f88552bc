#pragma once
// DDS-backed implementations of the rollout's interfaces: the same loop that runs in one
// process drives a remote backbone and a remote memory store. Error replies become uniwm::Error
// with the server's message; a dead server is replaced transparently (see service.h).
#include <optional>

#include <map>

#include "components/common/kv_provenance.h"
#include "components/common/service.h"
#include "planner/interfaces.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::components {

using BackboneClient = ServiceClient<uniwm::msg::BackboneRequestPubSubType, uniwm::msg::BackboneReplyPubSubType>;
using MemoryClient = ServiceClient<uniwm::msg::MemoryRequestPubSubType, uniwm::msg::MemoryReplyPubSubType>;
using TokenizerClient = ServiceClient<uniwm::msg::TokenizerRequestPubSubType, uniwm::msg::TokenizerReplyPubSubType>;

inline constexpr const char* kBackboneService = "uniwm/backbone";
inline constexpr const char* kMemoryService = "uniwm/memory";
inline constexpr const char* kTokenizerService = "uniwm/tokenizer";
// Navigation requests: outside clients call the gateway, the gateway calls a planner.
inline constexpr const char* kNavigateService = "uniwm/navigate";
inline constexpr const char* kPlannerService = "uniwm/planner";
using NavigationClient = ServiceClient<uniwm::msg::NavigationRequestPubSubType, uniwm::msg::NavigationReplyPubSubType>;
using NavigationServer = ServiceServer<uniwm::msg::NavigationRequestPubSubType, uniwm::msg::NavigationReplyPubSubType>;

// Names a composed memory (one entry of parts per memory layer) in a generate request instead of
// sending its tensors.
void put_memory_parts(uniwm::msg::BackboneRequest& rq, const worldmodel::AttentionMemory& memory, const MemoryComposition& parts);

// `provenance` (shared with the RemoteMemoryStore of the same planner; may be null) lets a fused
// memory made of this backbone's own extracts go by reference.
class RemoteBackbone final : public planner::Backbone {
 public:
  RemoteBackbone(Participant& p, int kv_heads, KvProvenance* provenance = nullptr, CallOptions options = {});
  std::vector<worldmodel::LayerKv> extract(std::span<const int> prompt, worldmodel::Segment span, std::span<const int> layers,
                                           bool published_quirks) override;
  std::vector<int> generate(std::span<const int> prompt, planner::Role role, const worldmodel::DecodingSettings& decoding,
                            const worldmodel::AttentionMemory* memory) override;
  // Sent with every request: the backbone keys its prefix cache by this client and handle, so
  // a replaced backbone (which holds none) recomputes.
  void use_prefix_handle(std::uint64_t handle) override;
  BackboneClient& client() { return client_; }
  // Prompt positions the backbone reused for the last answer (its reply's reused_tokens).
  int last_reused_tokens() const { return last_reused_tokens_; }

 private:
  BackboneClient client_;
  // Notes the reply's reused_tokens, and says when a server first reuses the episode's prefix.
  void note_reuse(const uniwm::msg::BackboneReply& reply);
  std::uint64_t prefix_handle_ = 0;
  int last_reused_tokens_ = 0;
  std::string reuse_noted_for_;
  int kv_heads_;
  KvProvenance* provenance_;
  CallOptions options_;
  // The memory sent with the last generate request: the same memory again goes by reference.
  worldmodel::AttentionMemory sent_memory_;
  std::uint64_t sent_memory_id_ = 0;
  // Extract ids below this were answered by a backbone that has since been replaced.
  std::uint64_t first_held_origin_ = 0;
};

class RemoteMemoryStore final : public planner::MemoryStore {
 public:
  // `fusion`: the settings this client fuses with; a store that states others in a reply is
  // refused (uniwm::Error naming the field and both values).
  // `provenance`: see RemoteBackbone; fused memory applied here is noted with its composition.
  RemoteMemoryStore(Participant& p, int kv_heads, memory::MemoryConfig fusion, KvProvenance* provenance = nullptr,
                    CallOptions options = {});
  void reset(std::uint64_t episode) override;
  worldmodel::AttentionMemory fuse(std::uint64_t episode, const memory::IntraStepMemory& current) override;
  void append(std::uint64_t episode, const memory::IntraStepMemory& entry) override;
  // The episode's bank size as the store reports it.
  std::uint32_t entries(std::uint64_t episode);
  MemoryClient& client() { return client_; }

 private:
  void note_composition(const worldmodel::AttentionMemory& fused, const memory::IntraStepMemory& current, const memory::FusionPlan& plan);
  MemoryClient::Response call(std::uint8_t op, std::uint64_t episode, int step, const std::vector<worldmodel::LayerKv>& kv,
                              bool want_kv = false, bool by_reference = false);
  MemoryClient client_;
  int kv_heads_;
  memory::MemoryConfig fusion_;
  KvProvenance* provenance_;
  CallOptions options_;
  // This client's copy of the entries the store acknowledged for its current episode: a fusion
  // plan is applied to it instead of receiving the fused tensors. The store stays the system of
  // record; a copy that disagrees with it (another size) is not used.
  std::uint64_t mirror_episode_ = 0;
  bool mirror_valid_ = false;
  memory::CrossStepBank mirror_;
  std::map<int, std::uint64_t> mirror_extracts_;  // step -> the backbone extract it came from, where known
  // The current entry of the last fuse: appending that same entry goes by reference.
  std::uint64_t fused_episode_ = 0;
  std::optional<memory::IntraStepMemory> fused_current_;
};

// Encodes and decodes through the tokenizer node; the geometry (size, tokens, codebook) is that
// of the model folder's tokenizer, which the node must serve too (checked on the first call).
class RemoteImageTokenizer final : public worldmodel::ImageTokenizer {
 public:
  RemoteImageTokenizer(Participant& p, std::shared_ptr<const worldmodel::ImageTokenizer> local, CallOptions options = {});
  std::string kind() const override { return local_->kind(); }
  int image_size() const override { return local_->image_size(); }
  int tokens_per_image() const override { return local_->tokens_per_image(); }
  int codebook_size() const override { return local_->codebook_size(); }
  const worldmodel::Codebook& codebook() const override { return local_->codebook(); }
  std::vector<int> encode(const cv::Mat& image) const override;
  cv::Mat decode(std::span<const int> ids) const override;
  std::vector<int> reencode(std::span<const int> ids) const override;
  cv::Mat preprocess(const cv::Mat& image) const override { return local_->preprocess(image); }
  TokenizerClient& client() const { return client_; }

 private:
  // Sends an image op (its request id set here) and checks that an image's codes came back.
  std::vector<int> image_codes(uniwm::msg::TokenizerRequest& rq) const;
  std::shared_ptr<const worldmodel::ImageTokenizer> local_;
  mutable TokenizerClient client_;
  CallOptions options_;
};

}  // namespace uniwm::components
