// uniwm-planner: runs navigation episodes with the rollout engine through the remote tokenizer,
// backbone and memory store. With --data it runs benchmark episodes and writes the evaluation
// outputs; with --serve it answers navigation requests (rq/uniwm/plannerRequest), which the
// gateway forwards from outside clients.
#include <fstream>
#include <iostream>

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
  app.add_option("--model", c.model, "model folder (the same one the nodes serve)")->required();
  app.add_flag("--serve", serve, "answer navigation requests from the gateway instead of running benchmark episodes");
  app.add_option("--data", c.data, "dataset folders (benchmark episodes)");
  app.add_option("--out", c.out, "output folder (benchmark episodes)");
  app.add_option("--memory", c.memory_modes, "memory variants: none, intra, intra+cross");
  app.add_option("--max-steps", c.max_steps, "step limit per episode");
  app.add_option("--max-episodes", c.max_episodes, "episodes per dataset");
  app.add_option("--image-episodes", c.image_episodes, "episodes per dataset for the imagination metrics");
  app.add_option("--closed-loop", c.closed_loop, "also run the last memory variant closed loop in the simulator");
  add_remote_options(app, o);
  return run_node("uniwm-planner", app, argc, argv, [&] {
    if (!serve) {
      if (c.data.empty() || c.out.empty()) throw UsageError("--data and --out are required unless --serve is given");
      navigate_remote(c, o);
      std::cout << std::ifstream(c.out + "/table.md").rdbuf();
      return;
    }
    const auto bundle = planner::ModelBundle::load(c.model);
    RemoteSystem system(bundle, o);
    NavigationService service(bundle, system);
    NavigationServer server(system.participant(), kPlannerService, [&](const auto& rq, auto&&) { return service.handle(rq); });
    server.on_error = [](const std::string& m) { log_line("uniwm-planner", "request failed: " + m); };
    log_line("uniwm-planner", "serving navigation requests on domain " + std::to_string(o.participant.domain));
    server.run(stop_requested());
    log_line("uniwm-planner", "stopped");
  });
}
