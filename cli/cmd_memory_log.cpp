// uniwm memory-log LOG: what a memory store's log holds (entries and steps per episode, resets)
// and what replay would skip or cut, read without changing the file.
#include <iostream>

#include "cli/commands.h"
#include "memory/memory_log.h"

namespace uniwm::cli {

void add_memory_log_command(CLI::App& app, Action& run) {
  auto* cmd = app.add_subcommand("memory-log", "Summarise a uniwm-memory log (entries per episode, damage), without changing it");
  auto path = std::make_shared<std::string>();
  cmd->add_option("log", *path, "the memory store's --log file")->required()->check(CLI::ExistingFile);
  cmd->callback([&run, path] {
    run = [path] {
      const memory::MemoryLog log(*path, memory::LogAccess::ReadOnly);
      std::cout << log.recovery().summary(*path) << "\n";
      for (const auto& [episode, steps] : log.steps_by_episode()) {
        std::cout << "episode " << episode << ": " << steps.size() << " entries, steps";
        for (int s : steps) std::cout << " " << s;
        std::cout << "\n";
      }
    };
  });
}

}  // namespace uniwm::cli
