#pragma once
// The backbone node's request handler: prefill/extract and constrained generation for both
// roles over the in-process backbone, with every request field checked first.
#include "components/common/remote_components.h"
#include "planner/local_components.h"
#include "planner/model_bundle.h"

namespace uniwm::components {

using BackboneServer = ServiceServer<uniwm::msg::BackboneRequestPubSubType, uniwm::msg::BackboneReplyPubSubType>;

class BackboneService {
 public:
  explicit BackboneService(const planner::ModelBundle& bundle);
  BackboneServer::Answer handle(const uniwm::msg::BackboneRequest& rq, std::vector<worldmodel::LayerKv>&& memory);

 private:
  const planner::ModelBundle& bundle_;
  planner::LocalBackbone backbone_;
};

}  // namespace uniwm::components
