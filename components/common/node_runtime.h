#pragma once
// What every node executable shares: the DDS options on its command line, a stop flag set by
// SIGINT/SIGTERM, one-line logging, and the exit codes (1 error, 2 usage).
#include <CLI/CLI.hpp>
#include <atomic>
#include <string>

#include "components/common/participant.h"

namespace uniwm::components {

void add_participant_options(CLI::App& app, ParticipantOptions& o);
// Set once SIGINT or SIGTERM arrives.
const std::atomic<bool>& stop_requested();
void install_stop_handlers();
void log_line(const std::string& node, const std::string& message);
// Runs body(), turning exceptions into one line on stderr and the project's exit codes.
int run_node(const std::string& node, CLI::App& app, int argc, char** argv, const std::function<void()>& body);

}  // namespace uniwm::components
