#pragma once
// Each subcommand group registers itself on the app and sets `run` when it is chosen.
#include <CLI/CLI.hpp>
#include <functional>

#include "planner/evaluation.h"

namespace uniwm::cli {

using Action = std::function<void()>;

void add_tokenizer_commands(CLI::App& app, Action& run);
void add_text_commands(CLI::App& app, Action& run);
void add_inspect_command(CLI::App& app, Action& run);
void add_model_commands(CLI::App& app, Action& run);
void add_dataset_commands(CLI::App& app, Action& run);
void add_sim_commands(CLI::App& app, Action& run);
void add_metrics_commands(CLI::App& app, Action& run);
void add_train_command(CLI::App& app, Action& run);
void add_diagnose_command(CLI::App& app, Action& run);
void add_eval_command(CLI::App& app, Action& run);
void add_imagine_command(CLI::App& app, Action& run);
void add_navigate_command(CLI::App& app, Action& run);
void add_replay_command(CLI::App& app, Action& run);
void add_request_command(CLI::App& app, Action& run);
void add_memory_log_command(CLI::App& app, Action& run);
// The options eval and navigate share.

}  // namespace uniwm::cli
