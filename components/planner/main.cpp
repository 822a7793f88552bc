// uniwm-planner: runs navigation episodes with the rollout engine through the remote tokenizer,
// backbone and memory store, and writes the evaluation outputs.
#include <fstream>
#include <iostream>

#include "components/common/node_runtime.h"
#include "components/planner/remote_navigation.h"

using namespace uniwm;
using namespace uniwm::components;

int main(int argc, char** argv) {
  CLI::App app{"uniwm-planner: runs episodes through the distributed UniWM system"};
  planner::EvalConfig c;
  RemoteNavigationOptions o;
  o.participant.name = "uniwm-planner";
  app.add_option("--model", c.model, "model folder (the same one the nodes serve)")->required();
  app.add_option("--data", c.data, "dataset folders")->required();
  app.add_option("--out", c.out, "output folder")->required();
  app.add_option("--memory", c.memory_modes, "memory variants: none, intra, intra+cross");
  app.add_option("--max-steps", c.max_steps, "step limit per episode");
  app.add_option("--max-episodes", c.max_episodes, "episodes per dataset");
  app.add_option("--image-episodes", c.image_episodes, "episodes per dataset for the imagination metrics");
  app.add_option("--closed-loop", c.closed_loop, "also run the last memory variant closed loop in the simulator");
  add_remote_options(app, o);
  return run_node("uniwm-planner", app, argc, argv, [&] {
    navigate_remote(c, o);
    std::cout << std::ifstream(c.out + "/table.md").rdbuf();
  });
}
