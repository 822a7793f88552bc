#pragma once
// The start of a server node (backbone, memory store, tokenizer): join the domain, create the
// server and, with --wait-recorders N, wait until N recorders have matched its answers before
// serving, so that a recording of the run holds every answer (the planner's --wait-recorders
// covers only the planner's own writers). Under DDS Security two participants have been seen
// never to authenticate (docs/RELIABILITY.md); a new participant is discovered and keyed afresh,
// so a server still missing a recorder after kRejoinDomainAfter leaves the domain and joins
// again. It has served nothing yet, so nothing is lost; a client that found the old participant
// re-issues its request to the new one.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <memory>
#include <string>
#include <thread>

#include "components/common/node_runtime.h"
#include "worldmodel/error.h"

namespace uniwm::components {

struct ServerStartOptions {
  int recorders = 0;              // recorders to wait for before serving
  double discovery_seconds = 30;  // how long to wait for them in all
};

void add_server_start_options(CLI::App& app, ServerStartOptions& o);

template <class Server>
struct JoinedServer {
  std::unique_ptr<Participant> participant;  // declared first: deleted after its server's endpoints
  std::unique_ptr<Server> server;
};

// make(participant) creates the server on that participant; called again on each rejoin.
template <class Server, class Make>
JoinedServer<Server> join_as_server(const std::string& node, const ParticipantOptions& po, const ServerStartOptions& o, Make make) {
  using std::chrono::milliseconds;
  using clock = std::chrono::steady_clock;
  const auto deadline = clock::now() + milliseconds(static_cast<long>(o.discovery_seconds * 1000));
  if (o.recorders > 0) log_line(node, "waiting for " + std::to_string(o.recorders) + " recorder(s) to match its answers (--wait-recorders)");
  for (;;) {
    JoinedServer<Server> joined;
    joined.participant = std::make_unique<Participant>(po);
    joined.server = make(*joined.participant);
    if (o.recorders <= 0) return joined;
    const auto left = std::chrono::duration_cast<milliseconds>(deadline - clock::now());
    const bool last_try = left <= kRejoinDomainAfter;  // decided before the wait, which may end a tick short of the deadline
    const auto until = clock::now() + std::min(left, kRejoinDomainAfter);
    while (joined.server->recorders() < o.recorders && clock::now() < until && !stop_requested())
      std::this_thread::sleep_for(milliseconds(20));
    const std::string seen = joined.server->describe_peers();
    if (joined.server->recorders() >= o.recorders || stop_requested()) {
      log_line(node, std::to_string(joined.server->recorders()) + " recorder(s) matched (" + seen + ")");
      return joined;
    }
    const std::string missing = std::to_string(o.recorders) + " recorder(s) asked for (--wait-recorders), " +
                                std::to_string(joined.server->recorders()) + " matched on domain " + std::to_string(po.domain);
    if (last_try) throw Error(missing + " within " + std::to_string(static_cast<int>(o.discovery_seconds)) + " s (" + seen + ")");
    log_line(node, missing + " after " + std::to_string(std::chrono::duration_cast<std::chrono::seconds>(kRejoinDomainAfter).count()) +
                       " s (" + seen + "): rejoining the domain with a new participant");
  }
}

}  // namespace uniwm::components
