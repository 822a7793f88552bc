#pragma once
// The planner's navigation service (rq/uniwm/plannerRequest, called by the gateway for outside
// clients): one episode from a start view, a goal view and a start pose in metres, run by the
// same rollout engine through the remote components, recorded like benchmark episodes.
#include "components/planner/remote_navigation.h"

namespace uniwm::components {

class NavigationService {
 public:
  NavigationService(const planner::ModelBundle& bundle, RemoteSystem& system);
  // Throws uniwm::Error naming the field at fault before any component is called.
  NavigationServer::Answer handle(const uniwm::msg::NavigationRequest& rq);

 private:
  const planner::ModelBundle& bundle_;
  RemoteSystem& system_;
  planner::EvalComponents components_;
};

}  // namespace uniwm::components
