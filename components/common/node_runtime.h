#pragma once
// What every node executable shares: the DDS options on its command line, a stop flag set by
// SIGINT/SIGTERM, one-line logging, and the exit codes (1 error, 2 usage).
#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <string>

#include "components/common/participant.h"

namespace uniwm::components {

void add_participant_options(CLI::App& app, ParticipantOptions& o);
// A node still missing a peer it waits for at its start this long (endpoints replaced meanwhile
// where it can) leaves the domain and joins again as a new participant: under DDS Security two
// participants have been seen never to authenticate (docs/RELIABILITY.md).
inline constexpr std::chrono::milliseconds kRejoinDomainAfter{15000};
// Set once SIGINT or SIGTERM arrives.
const std::atomic<bool>& stop_requested();
void install_stop_handlers();
void log_line(const std::string& node, const std::string& message);
// K/V chunks are allocated and freed by the megabyte: keep freed memory in the heap instead of
// returning it to the kernel, so the next block does not page-fault its way in (measured: a
// quarter of the 64 MB transfer time). Called by run_node; benchmarks call it too.
void keep_freed_memory_for_reuse();
// Runs body(), turning exceptions into one line on stderr and the project's exit codes.
int run_node(const std::string& node, CLI::App& app, int argc, char** argv, const std::function<void()>& body);

// The serving part of every server node: log lines for failed requests (a few a second at
// most), `serving` once (scripts and tests wait for "serving"), requests until SIGINT/SIGTERM,
// then "stopped" with what was served.
template <class Server>
void serve_until_stopped(const std::string& node, Server& server, const std::string& serving) {
  server.on_error = [node](const std::string& m) { log_line(node, "request failed: " + m); };
  log_line(node, serving);
  server.run(stop_requested());
  const auto c = server.counts();
  log_line(node, "stopped; requests answered " + std::to_string(c.served) + " (" + std::to_string(c.failed) + " with an error), dropped unanswered " +
                     std::to_string(c.dropped) + ", answers with no reader to reach " + std::to_string(c.unreachable) +
                     " (" + std::to_string(c.delivered_late) + " delivered once it matched)");
}

}  // namespace uniwm::components
