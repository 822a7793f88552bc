// K/V blocks between two processes on this host over the project's DDS transport (KvBlock
// chunks, shared memory / data-sharing as configured in participant.cpp): a child process
// echoes every chunk back; one-way time is half the round trip. memcpy bandwidth of the same
// sizes is measured in the same run as this machine's peak.
//   build/bench/kv_transfer_bench [--benchmark_...]    (spawns itself with --echo)
// UNIWM_KV_BENCH_PROFILES=FILE gives both processes that profiles file; UNIWM_KV_BENCH_SECURITY=DIR
// (deploy/security/make_security.sh's output) gives the sender the planner's and the echo the
// backbone's secure profiles, for the cost of DDS Security. The blocks travel on the backbone's
// K/V topics, which those identities may use.
#include <benchmark/benchmark.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <thread>
#include <vector>

#include "components/common/endpoints.h"
#include "components/common/kv_blocks.h"
#include "components/common/node_runtime.h"

extern char** environ;

using namespace uniwm;
using namespace uniwm::components;

namespace {

constexpr int kWidth = 1024;  // floats per token row

std::vector<worldmodel::LayerKv> layer_of_megabytes(int mb) {
  const int tokens = mb * 1024 * 1024 / (2 * kWidth * 4);
  worldmodel::LayerKv l{0, worldmodel::RowMatrix::Constant(tokens, kWidth, 0.5f), worldmodel::RowMatrix::Constant(tokens, kWidth, -0.5f)};
  return {std::move(l)};
}

const char* kPing = "rq/uniwm/backboneKv";
const char* kPong = "rr/uniwm/backboneKv";

// The participant of one side: the environment's profiles (see the top), else loopback only.
ParticipantOptions side(int domain, const char* name, const char* principal) {
  ParticipantOptions o;
  o.domain = domain;
  o.name = name;
  o.loopback_only = true;
  if (const char* dir = std::getenv("UNIWM_KV_BENCH_SECURITY"); dir && *dir)
    o.profiles_file = std::string(dir) + "/" + principal + "/profiles.xml";
  else if (const char* file = std::getenv("UNIWM_KV_BENCH_PROFILES"); file && *file)
    o.profiles_file = file;
  return o;
}

int echo(int domain) {
  Participant p(side(domain, "kv-bench-echo", "backbone"));
  Writer<uniwm::msg::KvBlockPubSubType> pong(p, kPong, Channel::Bulk);
  Reader<uniwm::msg::KvBlockPubSubType> ping(p, kPing, Channel::Bulk, [&](auto&& r) { pong.write(r.sample); });
  static std::atomic<bool> stop{false};
  std::signal(SIGTERM, [](int) { stop = true; });
  while (!stop) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  return 0;
}

struct Link {
  pid_t child = -1;
  std::unique_ptr<Participant> p;
  std::unique_ptr<Writer<uniwm::msg::KvBlockPubSubType>> ping;
  KvAssembler assembler;
  std::unique_ptr<Reader<uniwm::msg::KvBlockPubSubType>> pong;

  explicit Link(const char* self) {
    const int domain = 150 + getpid() % 80;
    const std::string d = std::to_string(domain);
    char* args[] = {const_cast<char*>(self), const_cast<char*>("--echo"), const_cast<char*>(d.c_str()), nullptr};
    posix_spawn(&child, self, nullptr, nullptr, args, environ);
    p = std::make_unique<Participant>(side(domain, "kv-bench", "planner"));
    ping = std::make_unique<Writer<uniwm::msg::KvBlockPubSubType>>(*p, kPing, Channel::Bulk);
    pong = std::make_unique<Reader<uniwm::msg::KvBlockPubSubType>>(*p, kPong, Channel::Bulk,
                                                                     [this](auto&& r) { assembler.add(r.sample); });
    ping->wait_for_readers(1, std::chrono::seconds(20));
    pong->wait_for_writers(1, std::chrono::seconds(20));
    // Both directions matched on both sides: a small block makes the round trip.
    const std::vector<worldmodel::LayerKv> tiny{{0, worldmodel::RowMatrix::Zero(1, 8), worldmodel::RowMatrix::Zero(1, 8)}};
    for (std::uint64_t id = 1ull << 40;; ++id) {
      for (const auto& b : to_blocks(tiny, {id, 0, 0, 0, 1})) ping->write(b);
      try {
        assembler.take(id, 1, std::chrono::milliseconds(200));
        break;
      } catch (const Error&) {
        if (id > (1ull << 40) + 100) throw;
      }
    }
  }
  ~Link() {
    pong.reset();
    ping.reset();
    p.reset();
    if (child > 0) {
      kill(child, SIGTERM);
      waitpid(child, nullptr, 0);
    }
  }
};

const char* g_self = nullptr;
Link& link() {
  static Link l(g_self);
  return l;
}

void BM_KvRoundTrip(benchmark::State& state) {
  const int mb = static_cast<int>(state.range(0));
  const auto layers = layer_of_megabytes(mb);
  Link& l = link();
  std::uint64_t id = 0;
  std::size_t bytes = 0;
  for (auto _ : state) {
    const auto blocks = to_blocks(layers, {++id, 0, 0, 0, 8});  // encoding is part of the cost
    bytes = 0;
    const auto t0 = std::chrono::steady_clock::now();
    for (const auto& b : blocks) {
      l.ping->write(b);
      bytes += b.payload().size();
    }
    const auto back = l.assembler.take(id, 1, std::chrono::seconds(30));
    const double rtt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    benchmark::DoNotOptimize(back);
    state.SetIterationTime(rtt / 2);  // one way
  }
  state.SetBytesProcessed(static_cast<int64_t>(bytes) * state.iterations());
  state.counters["MB"] = static_cast<double>(bytes) / (1 << 20);
}
BENCHMARK(BM_KvRoundTrip)->Arg(1)->Arg(64)->UseManualTime()->Unit(benchmark::kMillisecond)->MinTime(2.0);

void BM_Memcpy(benchmark::State& state) {
  const std::size_t n = static_cast<std::size_t>(state.range(0)) << 20;
  std::vector<char> a(n, 1), b(n, 0);
  for (auto _ : state) {
    std::memcpy(b.data(), a.data(), n);
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(static_cast<int64_t>(n) * state.iterations());
}
BENCHMARK(BM_Memcpy)->Arg(1)->Arg(64)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  keep_freed_memory_for_reuse();  // as the nodes do
  if (argc == 3 && std::strcmp(argv[1], "--echo") == 0) return echo(std::atoi(argv[2]));
  g_self = argv[0];
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
