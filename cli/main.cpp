// uniwm: one executable, git-style subcommands. Exit codes: 0 success, 1 runtime error,
// 2 usage error; errors are one line on stderr.
#include <CLI/CLI.hpp>
#include <iostream>

#include "cli/commands.h"
#include "uniwm/version.h"
#include "worldmodel/error.h"

int main(int argc, char** argv) {
  CLI::App app{"UniWM: a unified, memory-augmented world model for visual navigation"};
  app.name("uniwm");
  app.set_version_flag("--version", std::string("uniwm ") + uniwm::kVersion);
  app.require_subcommand(1);
  uniwm::cli::Action run;
  uniwm::cli::add_tokenizer_commands(app, run);
  uniwm::cli::add_text_commands(app, run);
  uniwm::cli::add_inspect_command(app, run);
  uniwm::cli::add_model_commands(app, run);
  uniwm::cli::add_dataset_commands(app, run);
  uniwm::cli::add_sim_commands(app, run);
  uniwm::cli::add_metrics_commands(app, run);
  uniwm::cli::add_train_command(app, run);
  uniwm::cli::add_eval_command(app, run);
  uniwm::cli::add_diagnose_command(app, run);
  uniwm::cli::add_imagine_command(app, run);
  uniwm::cli::add_navigate_command(app, run);
  uniwm::cli::add_replay_command(app, run);
  uniwm::cli::add_request_command(app, run);
  uniwm::cli::add_memory_log_command(app, run);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
    std::cerr << "uniwm: usage error: " << e.what() << " (see uniwm --help)\n";
    return 2;
  }
  try {
    if (run) run();
  } catch (const uniwm::UsageError& e) {
    std::cerr << "uniwm: usage error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "uniwm: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
