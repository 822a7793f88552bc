// uniwm-planner: runs navigation episodes with the rollout engine through the remote tokenizer,
// backbone and memory store. With --data it runs benchmark episodes and writes the evaluation
// outputs; with --serve it answers navigation requests (rq/uniwm/plannerRequest), which the
// gateway forwards from outside clients.
#include <fstream>
#include <iostream>

#include "cli/eval_options.h"
#include "components/common/node_runtime.h"
#include "components/planner/navigation_service.h"

using namespace uniwm;
using namespace uniwm::components;

int main(int argc, char** argv) {
  CLI::App app{"uniwm-planner: runs episodes through the distributed UniWM system"};
  planner::EvalConfig c;
  RemoteNavigationOptions o;
  o.participant.name = "uniwm-planner";
  bool serve = false;
  // The same options as `uniwm navigate`; --data and --out only for benchmark episodes.
  cli::add_eval_options(app, c, false);
  app.add_flag("--serve", serve, "answer navigation requests from the gateway instead of running benchmark episodes");
  add_remote_options(app, o);
  return run_node("uniwm-planner", app, argc, argv, [&] {
    if (!serve) {
      if (c.data.empty() || c.out.empty()) throw UsageError("--data and --out are required unless --serve is given");
      navigate_remote(c, o);
      std::cout << std::ifstream(c.out + "/table.md").rdbuf();
      return;
    }
    planner::ModelBundle bundle = planner::ModelBundle::load(c.model, {c.adapter, c.merge_adapter});
    planner::apply_overrides(bundle, c, c.model);
    RemoteSystem system(bundle, o);
    NavigationService service(bundle, system);
    NavigationServer server(system.participant(), kPlannerService, [&](const auto& rq, auto&&) { return service.handle(rq); });
    serve_until_stopped("uniwm-planner", server, "serving navigation requests on domain " + std::to_string(o.participant.domain));
  });
}
