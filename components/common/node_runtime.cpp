#include "components/common/node_runtime.h"

#include <malloc.h>

#include <chrono>
#include <csignal>
#include <ctime>
#include <iomanip>
#include <iostream>
#include <mutex>

#include "components/common/server_start.h"
#include "worldmodel/error.h"

namespace uniwm::components {

namespace {
std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }
}  // namespace

void add_participant_options(CLI::App& app, ParticipantOptions& o) {
  app.add_option("--domain", o.domain, "DDS domain id")->check(CLI::Range(0, 232));
  app.add_option("--profiles", o.profiles_file, "Fast DDS XML profiles file (participant profile 'uniwm_participant')")
      ->check(CLI::ExistingFile);
  app.add_option("--name", o.name, "participant name, shown in replies and logs");
  app.add_option("--lease", o.lease_seconds, "participant lease in seconds (how fast peers notice this node is gone)")
      ->check(CLI::Range(0.2, 3600.0));
  app.add_flag("--loopback", o.loopback_only, "UDP on 127.0.0.1 only");
  app.add_option("--qos-profiles", o.qos_profiles_file,
                 "Fast DDS XML file with the endpoint profiles uniwm_<channel>_writer/_reader (default: $UNIWM_QOS_PROFILES or deploy/fastdds/qos.xml)")
      ->check(CLI::ExistingFile);
}

void add_server_start_options(CLI::App& app, ServerStartOptions& o) {
  app.add_option("--wait-recorders", o.recorders,
                 "wait (up to --discovery-timeout) until this many recorders (uniwm-logger) have matched this "
                 "server's answers before taking requests, so that a recording misses none")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--discovery-timeout", o.discovery_seconds, "seconds to wait for the recorders of --wait-recorders")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
}

const std::atomic<bool>& stop_requested() { return g_stop; }

void install_stop_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}

void log_line(const std::string& node, const std::string& message) {
  static std::mutex m;
  std::lock_guard lock(m);
  const auto t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  std::cerr << std::put_time(&tm, "%H:%M:%S") << " " << node << ": " << message << std::endl;
}

void keep_freed_memory_for_reuse() {
  mallopt(M_MMAP_THRESHOLD, 32 << 20);   // blocks up to 32 MiB from the heap (glibc's maximum)
  mallopt(M_TRIM_THRESHOLD, 512 << 20);  // and the heap's top stays mapped up to 512 MiB
}

int run_node(const std::string& node, CLI::App& app, int argc, char** argv, const std::function<void()>& body) {
  keep_freed_memory_for_reuse();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  install_stop_handlers();
  try {
    body();
  } catch (const UsageError& e) {
    log_line(node, std::string("error: ") + e.what());
    return 2;
  } catch (const std::exception& e) {
    log_line(node, std::string("error: ") + e.what());
    return 1;
  }
  return 0;
}

}  // namespace uniwm::components
