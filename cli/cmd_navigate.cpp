// uniwm navigate --model DIR --data DIR... --out DIR [--remote]: runs episodes with the rollout
// engine, in process or (--remote) through the distributed system's DDS nodes.
#include <fstream>
#include <iostream>

#include "cli/commands.h"
#include "cli/eval_options.h"
#include "components/planner/remote_navigation.h"

namespace uniwm::cli {

void add_navigate_command(CLI::App& app, Action& run) {
  auto* cmd = app.add_subcommand("navigate", "Run episodes with the rollout engine; --remote: through uniwm-tokenizer, "
                                             "uniwm-backbone and uniwm-memory over DDS");
  auto c = std::make_shared<planner::EvalConfig>();
  auto o = std::make_shared<components::RemoteNavigationOptions>();
  auto remote = std::make_shared<bool>(false);
  o->participant.name = "uniwm-planner";
  add_eval_options(*cmd, *c);
  cmd->add_flag("--remote", *remote, "run through the DDS nodes instead of in process");
  components::add_remote_options(*cmd, *o);
  cmd->callback([&run, c, o, remote] {
    run = [c, o, remote] {
      if (*remote) components::navigate_remote(*c, *o);
      else planner::evaluate(*c);
      std::cout << std::ifstream(c->out + "/table.md").rdbuf();
    };
  });
}

}  // namespace uniwm::cli
