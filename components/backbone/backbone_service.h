#pragma once
// The backbone node's request handler: prefill/extract and constrained generation for both
// roles over the in-process backbone, with every request field checked first.
#include <list>
#include <utility>

#include "components/common/remote_components.h"
#include "planner/local_components.h"
#include "planner/model_bundle.h"

namespace uniwm::components {

using BackboneServer = ServiceServer<uniwm::msg::BackboneRequestPubSubType, uniwm::msg::BackboneReplyPubSubType>;

class BackboneService {
 public:
  // cache_bytes bounds the K/V kept for references (extracts and the last memories); at least
  // the newest of each is always kept.
  explicit BackboneService(const planner::ModelBundle& bundle, std::size_t cache_bytes = std::size_t{1} << 30);
  BackboneServer::Answer handle(const uniwm::msg::BackboneRequest& rq, std::vector<worldmodel::LayerKv>&& memory);

 private:
  const planner::ModelBundle& bundle_;
  planner::LocalBackbone backbone_;
  // The last memories that came with generate requests, by request id: a client sends a memory
  // once per step and names it in the next request (memory_ref) instead of sending it again.
  std::list<std::pair<std::uint64_t, worldmodel::AttentionMemory>> memories_;
  // The last K/V this backbone extracted, by request id: memories composed of them arrive as
  // parts (origin, layer, factor) instead of tensors.
  std::list<std::pair<std::uint64_t, std::vector<worldmodel::LayerKv>>> extracted_;
  worldmodel::AttentionMemory compose(const uniwm::msg::BackboneRequest& rq) const;
  void trim_caches();
  std::size_t cache_bytes_;
};

}  // namespace uniwm::components
