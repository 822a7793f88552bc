// Crash-consistency campaign for the memory log, the store's system of record:
//   memory_log_campaign kills DIR ROUNDS SEED   a writer process appends entries (each reported
//       on a pipe once append() returned, i.e. acknowledged) and is SIGKILLed at a random moment,
//       ROUNDS times over the same log (opening and replay included); after every kill the log
//       is opened again and must hold every acknowledged entry, bit for bit.
//   memory_log_campaign damage LOG TRIALS SEED  copies of LOG with random bits flipped or cut at
//       a random offset; each copy must open, keep every record whose bytes are intact, and
//       report what it lost (damaged ranges, a torn tail).
// Prints one summary line; exits 1 on any lost acknowledged entry or failed open.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "log_damage.h"
#include "memory/memory_log.h"
#include "worldmodel/error.h"

namespace {

namespace fs = std::filesystem;
using uniwm::memory::IntraStepMemory;
using uniwm::memory::LayerKv;
using uniwm::memory::MemoryLog;

constexpr int kEpisodes = 4;
constexpr int kRoundsPerLog = 100;  // a fresh log after this many kills, so replay stays short

// The n-th entry the writer appends: its episode, step and values follow from n alone.
std::uint64_t episode_of(int n) { return 1 + n % kEpisodes; }
IntraStepMemory entry_of(int n) {
  IntraStepMemory e;
  e.step = n / kEpisodes;
  std::mt19937 rng(static_cast<unsigned>(n));
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int l = 0; l < 2; ++l) {
    LayerKv kv;
    kv.layer = 3 * l + 1;
    kv.k.resize(16 + n % 5, 64);
    kv.v.resize(kv.k.rows(), 64);
    for (Eigen::Index i = 0; i < kv.k.size(); ++i) kv.k.data()[i] = u(rng), kv.v.data()[i] = u(rng);
    e.layers.push_back(std::move(kv));
  }
  return e;
}
bool same(const IntraStepMemory& a, const IntraStepMemory& b) {
  if (a.step != b.step || a.layers.size() != b.layers.size()) return false;
  for (std::size_t i = 0; i < a.layers.size(); ++i)
    if (a.layers[i].layer != b.layers[i].layer || a.layers[i].k.rows() != b.layers[i].k.rows() || !(a.layers[i].k.array() == b.layers[i].k.array()).all() ||
        !(a.layers[i].v.array() == b.layers[i].v.array()).all())
      return false;
  return true;
}

// The writer: opens the log, appends entries from where it stands, reports each one appended.
[[noreturn]] void write_forever(const fs::path& log_path, int ack_fd) {
  MemoryLog log(log_path);
  int n = 0;
  for (std::uint64_t e = 1; e <= kEpisodes; ++e) n += static_cast<int>(log.bank(e).size());
  for (;; ++n) {
    log.append(episode_of(n), entry_of(n), static_cast<std::uint64_t>(n) + 1);
    const std::string line = std::to_string(n) + "\n";
    if (::write(ack_fd, line.data(), line.size()) < 0) ::_exit(3);
  }
}

// Whether entry n is in the log as written.
bool holds(const MemoryLog& log, int n) {
  for (const auto& e : log.bank(episode_of(n)).entries())
    if (e.step == n / kEpisodes) return same(e, entry_of(n));
  return false;
}

int kills(const fs::path& dir, int rounds, unsigned seed) {
  fs::create_directories(dir);
  std::mt19937 rng(seed);
  int acked_total = 0, lost = 0, torn = 0, in_replay = 0;
  std::set<int> acked;
  fs::path log_path;
  for (int round = 0; round < rounds; ++round) {
    if (round % kRoundsPerLog == 0) {
      log_path = dir / ("memory-" + std::to_string(round / kRoundsPerLog) + ".log");
      fs::remove(log_path);
      acked.clear();
    }
    int pipe_fd[2];
    if (::pipe(pipe_fd) != 0) return 2;
    const pid_t child = ::fork();
    if (child == 0) {
      ::close(pipe_fd[0]);
      write_forever(log_path, pipe_fd[1]);
    }
    ::close(pipe_fd[1]);
    // Kill points spread over the opening (replay, a cut) and the appends (writes, syncs).
    const auto delay = std::chrono::microseconds(std::uniform_int_distribution<int>(0, 40000)(rng));
    std::this_thread::sleep_for(delay);
    ::kill(child, SIGKILL);
    ::waitpid(child, nullptr, 0);
    int before = static_cast<int>(acked.size());
    std::string text;
    char buf[4096];
    for (ssize_t r; (r = ::read(pipe_fd[0], buf, sizeof buf)) > 0;) text.append(buf, static_cast<std::size_t>(r));
    ::close(pipe_fd[0]);
    for (std::size_t at = 0, nl; (nl = text.find('\n', at)) != std::string::npos; at = nl + 1) acked.insert(std::stoi(text.substr(at, nl - at)));
    if (static_cast<int>(acked.size()) == before) ++in_replay;
    acked_total += static_cast<int>(acked.size()) - before;
    try {
      MemoryLog log(log_path);
      torn += log.recovery().torn_bytes > 0;
      for (int n : acked)
        if (!holds(log, n)) {
          ++lost;
          std::cerr << "round " << round << ": acknowledged entry " << n << " is missing or changed\n";
        }
    } catch (const uniwm::Error& e) {
      std::cerr << "round " << round << ": the log does not open: " << e.what() << "\n";
      return 1;
    }
  }
  std::cout << "kill points " << rounds << ", acknowledged entries " << acked_total << ", lost " << lost << ", torn tails cut " << torn
            << ", kills before the first acknowledgement of a round " << in_replay << "\n";
  return lost == 0 ? 0 : 1;
}

std::string read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

int damage(const fs::path& source, int trials, unsigned seed) {
  // The records of the clean log: where each ends, and the entries it holds.
  const std::string clean = read_all(source);
  std::size_t records = 0;
  std::vector<std::uint64_t> ends;
  {
    MemoryLog log(source);
    records = log.recovery().entries + log.recovery().resets;
    if (!log.recovery().damaged.empty() || log.recovery().torn_bytes) {
      std::cerr << source << " is not clean: " << log.recovery().summary(source.string()) << "\n";
      return 2;
    }
  }
  for (std::uint64_t at = 0; at + 32 <= clean.size();) {
    std::uint32_t payload;
    std::memcpy(&payload, clean.data() + at + 28, 4);
    at += 32 + payload + 4;
    ends.push_back(at);
  }
  if (ends.size() != records) return 2;
  const fs::path copy = fs::temp_directory_path() / ("uniwm_damage_" + std::to_string(::getpid()) + ".log");
  std::mt19937 rng(seed);
  int failed = 0, lost = 0;
  std::size_t reported = 0, records_touched = 0;
  for (int trial = 0; trial < trials; ++trial) {
    std::string bytes = clean;
    const std::set<std::size_t> touched = uniwm::test::damage_log_bytes(bytes, ends, rng, trial, 8);
    std::ofstream(copy, std::ios::binary | std::ios::trunc).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    try {
      MemoryLog log(copy);
      const auto& rec = log.recovery();
      const std::size_t kept = rec.entries + rec.resets;
      if (kept + touched.size() < records) {
        ++lost;
        std::cerr << "trial " << trial << ": kept " << kept << " of " << records << " records with " << touched.size() << " touched\n";
      }
      reported += (!rec.damaged.empty() || rec.torn_bytes > 0 || !rec.skipped.empty()) ? 1 : 0;
      records_touched += touched.size();
    } catch (const uniwm::Error& e) {
      ++failed;
      std::cerr << "trial " << trial << ": does not open: " << e.what() << "\n";
    }
  }
  fs::remove(copy);
  std::cout << "damaged copies " << trials << " of a " << records << "-record log (" << clean.size() << " bytes): opened " << trials - failed
            << ", intact records lost " << lost << ", records touched " << records_touched << ", copies with the damage reported "
            << reported << "\n";
  return failed == 0 && lost == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 5 && std::string(argv[1]) == "kills") return kills(argv[2], std::stoi(argv[3]), static_cast<unsigned>(std::stoul(argv[4])));
  if (argc == 5 && std::string(argv[1]) == "damage") return damage(argv[2], std::stoi(argv[3]), static_cast<unsigned>(std::stoul(argv[4])));
  std::cerr << "usage: memory_log_campaign kills DIR ROUNDS SEED | damage LOG TRIALS SEED\n";
  return 2;
}
