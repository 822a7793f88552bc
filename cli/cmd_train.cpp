// uniwm train --config FILE.json: interleaved UniWM training (see planner/trainer.h).
#include <fstream>
#include <iostream>
#include <sstream>

#include "cli/commands.h"
#include "planner/progress_line.h"
#include "planner/trainer.h"

namespace uniwm::cli {

void add_train_command(CLI::App& app, Action& run) {
  auto* cmd = app.add_subcommand("train", "Train (or resume) a UniWM model from a JSON config");
  auto path = std::make_shared<std::string>();
  cmd->add_option("--config", *path, "training config .json")->required()->check(CLI::ExistingFile);
  cmd->callback([&run, path] {
    run = [path] {
      const auto config = planner::TrainConfig::read(*path);
      // Every step is a line of its own in a log file (planner/progress_line.h).
      planner::ProgressLine progress(planner::ProgressLine::InFile::EveryUpdate);
      const auto p = planner::train(config, [&progress](const planner::TrainProgress& p) {
        std::ostringstream line;
        line << "step " << p.step << "/" << p.steps << "  plan " << p.plan_loss << "  world " << p.world_loss << "  "
             << static_cast<int>(p.tokens_per_second) << " tok/s  ETA " << static_cast<int>(p.eta_seconds) << " s";
        progress.update(line.str(), p.step, p.steps);
      });
      progress.finish();
      std::cerr << "wrote " << config.out << " (step " << p.step << ")\n";
    };
  });
}

}  // namespace uniwm::cli
