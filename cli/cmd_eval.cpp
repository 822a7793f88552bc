// uniwm eval --model DIR --data DIR... --out DIR: navigation and imagination metrics.
#include <fstream>
#include <iostream>

#include "cli/commands.h"
#include "cli/eval_options.h"
#include "planner/evaluation.h"
#include "planner/action_probe.h"
#include "planner/stop_probe.h"
#include "planner/token_probe.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::cli {

void add_eval_command(CLI::App& app, Action& run) {
  auto* cmd = app.add_subcommand("eval", "Evaluate a model: SR/ATE/RPE per memory variant, SSIM/PSNR of imagination");
  auto c = std::make_shared<planner::EvalConfig>();
  add_eval_options(*cmd, *c);
  cmd->callback([&run, c] {
    run = [c] {
      planner::evaluate(*c);
      std::cout << std::ifstream(c->out + "/table.md").rdbuf();
    };
  });
}

namespace {
struct ProbeModel {
  std::string dir;
  std::string bin_choice;  // empty: the model's own
  planner::ModelBundle load() const {
    planner::ModelBundle m = planner::ModelBundle::load(dir);
    if (!bin_choice.empty()) m.decoding.bins = worldmodel::bin_choice_from(bin_choice, "--bin-choice");
    return m;
  }
};

void add_task_options(CLI::App& cmd, planner::ProbeConfig& c) {
  cmd.add_option("--data", c.data, "dataset folders")->required();
  cmd.add_option("--max-tasks", c.max_tasks, "trajectories per dataset")->capture_default_str();
  cmd.add_option("--test-fraction", c.test_fraction, "test split of generated datasets")->capture_default_str();
  cmd.add_option("--split-seed", c.split_seed, "seed of the split")->capture_default_str();
  cmd.add_flag("--training-split", c.training_split, "the training split of generated datasets instead of the test split");
}

void add_probe_options(CLI::App& cmd, ProbeModel& model, planner::ProbeConfig& c) {
  cmd.add_option("--model", model.dir, "model folder")->required();
  cmd.add_option("--bin-choice", model.bin_choice, "mode, median or mean (default: the model's decoding.bin_choice)");
  add_task_options(cmd, c);
}
}  // namespace

void add_diagnose_command(CLI::App& app, Action& run) {
  auto* diag = app.add_subcommand("diagnose", "Model diagnostics: stop (does the planner recognise its goal view?), actions (does it read its views?), tokens (can the image codes tell near from far?)");
  diag->require_subcommand(1);
  {
    auto* cmd = diag->add_subcommand("tokens", "Image codes and pixel RMSE of the goal probe's views against the goal view, for any tokenizer (JSON)");
    auto tokenizer = std::make_shared<std::string>();
    auto c = std::make_shared<planner::ProbeConfig>();
    cmd->add_option("--tokenizer", *tokenizer, "image tokenizer file (e.g. MODEL/image_tokenizer.safetensors)")->required();
    add_task_options(*cmd, *c);
    cmd->callback([&run, tokenizer, c] {
      run = [tokenizer, c] { std::cout << planner::probe_tokens(*worldmodel::load_image_tokenizer(*tokenizer), *c).to_json().dump() << "\n"; };
    });
  }
  {
    auto* cmd = diag->add_subcommand("stop", "P(Stop) at the goal view, one step before it, mid-path and near the goal (JSON)");
    auto model = std::make_shared<ProbeModel>();
    auto c = std::make_shared<planner::ProbeConfig>();
    add_probe_options(*cmd, *model, *c);
    cmd->callback([&run, model, c] {
      run = [model, c] {
        const planner::ModelBundle m = model->load();
        std::cout << planner::probe_stop(m, *c).to_json().dump() << "\n";
      };
    });
  }
  {
    auto* cmd = diag->add_subcommand("actions", "Teacher-forced action error per step against blind predictors (JSON)");
    auto model = std::make_shared<ProbeModel>();
    auto c = std::make_shared<planner::ProbeConfig>();
    auto direct = std::make_shared<bool>(false);
    add_probe_options(*cmd, *model, *c);
    cmd->add_flag("--direct-policy", *direct, "keep the current view at the start view (the direct-policy baseline's input)");
    cmd->callback([&run, model, c, direct] {
      run = [model, c, direct] {
        const planner::ModelBundle m = model->load();
        std::cout << planner::probe_actions(m, *c, *direct).to_json().dump() << "\n";
      };
    });
  }
}

}  // namespace uniwm::cli
