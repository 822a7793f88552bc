// uniwm train --config FILE.json: interleaved UniWM training (see planner/trainer.h).
#include <unistd.h>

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
      // On a terminal each step overwrites the last; into a file (a background run's log) each
      // step is a line of its own, so that the log reads with tail, grep and awk.
      const bool terminal = isatty(STDERR_FILENO) == 1;
      const auto p = planner::train(config, [terminal](const planner::TrainProgress& p) {
        std::cerr << (terminal ? "\r" : "") << "step " << p.step << "/" << p.steps << "  plan " << p.plan_loss << "  world "
                  << p.world_loss << "  " << static_cast<int>(p.tokens_per_second) << " tok/s  ETA " << static_cast<int>(p.eta_seconds)
                  << " s" << (terminal ? "   " : "\n") << std::flush;
      });
      std::cerr << (terminal ? "\n" : "") << "wrote " << config.out << " (step " << p.step << ")\n";
    };
  });
}

}  // namespace uniwm::cli
