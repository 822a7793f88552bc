// uniwm eval --model DIR --data DIR... --out DIR: navigation and imagination metrics.
#include <fstream>
#include <iostream>

#include "cli/commands.h"
#include "planner/evaluation.h"
#include "planner/stop_probe.h"

namespace uniwm::cli {

void add_eval_options(CLI::App& cmd, planner::EvalConfig& c) {
  cmd.add_option("--model", c.model, "model folder")->required();
  cmd.add_option("--data", c.data, "dataset folders")->required();
  cmd.add_option("--out", c.out, "output folder")->required();
  cmd.add_option("--baseline", c.baseline, "direct-policy model folder (trained with planner_only)");
  cmd.add_option("--memory", c.memory_modes, "memory variants: none, intra, intra+cross")->capture_default_str();
  cmd.add_option("--max-steps", c.max_steps, "step limit per episode")->capture_default_str();
  cmd.add_option("--max-episodes", c.max_episodes, "episodes per dataset")->capture_default_str();
  cmd.add_option("--image-episodes", c.image_episodes, "episodes per dataset for the imagination metrics")->capture_default_str();
  cmd.add_option("--test-fraction", c.test_fraction, "test split of generated datasets")->capture_default_str();
  cmd.add_option("--split-seed", c.split_seed, "seed of the split")->capture_default_str();
  cmd.add_flag("--training-split", c.training_split,
               "use the training split of generated datasets instead of the test split (to calibrate, e.g. --stop-threshold)");
  cmd.add_option("--threads", c.threads, "threads")->capture_default_str();
  cmd.add_option_function<std::vector<std::string>>(
         "--pair",
         [&c](const std::vector<std::string>& dirs) {
           c.pair_planner = dirs.at(0);
           c.pair_world = dirs.at(1);
         },
         "the separate planner + world-model pair: PLANNER_DIR WORLD_DIR (trained with roles planner / world)")
      ->expected(2);
  cmd.add_option("--stop-threshold", c.stop_threshold,
                 "decide Stop when its probability against moving exceeds this (default: the model's decoding.stop_threshold)");
  cmd.add_option("--closed-loop", c.closed_loop, "also run the last memory variant closed loop in the simulator")->capture_default_str();
}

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

void add_diagnose_command(CLI::App& app, Action& run) {
  auto* diag = app.add_subcommand("diagnose", "Model diagnostics: stop (does the planner recognise its goal view?)");
  diag->require_subcommand(1);
  auto* cmd = diag->add_subcommand("stop", "P(Stop) at the goal view, one step before it, mid-path and near the goal (JSON)");
  auto model = std::make_shared<std::string>();
  auto c = std::make_shared<planner::StopProbeConfig>();
  cmd->add_option("--model", *model, "model folder")->required();
  cmd->add_option("--data", c->data, "dataset folders")->required();
  cmd->add_option("--max-tasks", c->max_tasks, "trajectories per dataset")->capture_default_str();
  cmd->add_option("--test-fraction", c->test_fraction, "test split of generated datasets")->capture_default_str();
  cmd->add_option("--split-seed", c->split_seed, "seed of the split")->capture_default_str();
  cmd->add_flag("--training-split", c->training_split, "the training split of generated datasets instead of the test split");
  cmd->callback([&run, model, c] {
    run = [model, c] {
      const planner::ModelBundle m = planner::ModelBundle::load(*model);
      std::cout << planner::probe_stop(m, *c).to_json().dump() << "\n";
    };
  });
}

}  // namespace uniwm::cli
