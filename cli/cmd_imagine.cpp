// uniwm imagine --model DIR --data DIR... --out FILE: the model's imagined views of training
// tasks under their recorded actions, for training the planner on them (augment.imagined_views).
#include <iostream>

#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "planner/imagined_views.h"
#include "planner/progress_line.h"

namespace uniwm::cli {

void add_imagine_command(CLI::App& app, Action& run) {
  auto* cmd = app.add_subcommand("imagine", "Imagine every view of chosen training tasks under their recorded actions (JSON lines, for augment.imagined_views)");
  auto c = std::make_shared<planner::ImagineConfig>();
  cmd->add_option("--model", c->model, "model folder")->required();
  cmd->add_option("--data", c->data, "dataset folders (the training config's)")->required();
  cmd->add_option("--out", c->out, "output file (.jsonl)")->required();
  cmd->add_option("--max-tasks", c->max_tasks, "training tasks per dataset, a seeded choice")->capture_default_str();
  cmd->add_option("--seed", c->seed, "seed of the choice")->capture_default_str();
  cmd->add_option("--test-fraction", c->test_fraction, "test split (the training config's)")->capture_default_str();
  cmd->add_option("--split-seed", c->split_seed, "seed of the split (the training config's)")->capture_default_str();
  cmd->add_option("--threads", c->threads, "compute threads")->capture_default_str();
  cmd->callback([&run, c] {
    run = [c] {
      planner::ProgressLine progress;
      const auto s = planner::imagine_training_views(*c, [&progress](int done, int total) {
        progress.update("imagined " + std::to_string(done) + "/" + std::to_string(total) + " tasks", done, total);
      });
      progress.finish();
      std::cout << nlohmann::json{{"tasks", s.tasks}, {"views", s.views}, {"tasks_without_view", s.tasks_without_view},
                                  {"seconds", s.seconds}, {"out", c->out}}.dump() << "\n";
    };
  });
}

}  // namespace uniwm::cli
