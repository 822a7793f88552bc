// uniwm train --config FILE.json: interleaved UniWM training (see planner/trainer.h).
#include <fstream>
#include <iostream>

#include "cli/commands.h"
#include "planner/trainer.h"

namespace uniwm::cli {

void add_train_command(CLI::App& app, Action& run) {
  auto* cmd = app.add_subcommand("train", "Train (or resume) a UniWM model from a JSON config");
  auto path = std::make_shared<std::string>();
  cmd->add_option("--config", *path, "training config .json")->required()->check(CLI::ExistingFile);
  cmd->callback([&run, path] {
    run = [path] {
      const auto config = planner::TrainConfig::read(*path);
      const auto p = planner::train(config, [](const planner::TrainProgress& p) {
        std::cerr << "\rstep " << p.step << "/" << p.steps << "  plan " << p.plan_loss << "  world " << p.world_loss << "  "
                  << static_cast<int>(p.tokens_per_second) << " tok/s  ETA " << static_cast<int>(p.eta_seconds) << " s   "
                  << std::flush;
      });
      std::cerr << "\nwrote " << config.out << " (step " << p.step << ")\n";
    };
  });
}

}  // namespace uniwm::cli
