#pragma once
// The base of the suites that run node processes: what they compare with (three office
// trajectories of the built-in simulator, seed 5, and their episodes run in process by `uniwm
// navigate`, every prompt recomputed whole, where the nodes reuse prefixes), made once per
// suite, and per test a DDS domain id and a folder of its own, the processes stopped after it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "../test_util.h"
#include "node_process.h"

namespace uniwm::test {

// The committed default model, and the folder of the node executables.
inline const std::string kModel = std::string(UNIWM_SOURCE_DIR) + "/models/default";
inline const std::string kNodes = UNIWM_NODE_DIR;

// The navigate options of those runs: two episodes of at most 8 steps, intra+cross memory, open loop.
inline std::string reference_args(const std::string& data, const std::filesystem::path& out, int episodes = 2) {
  return "--model " + kModel + " --data " + data + " --out " + out.string() + " --max-episodes " + std::to_string(episodes) +
         " --max-steps 8 --memory intra+cross --closed-loop false --image-episodes 1 --test-fraction 1";
}

class NodeSuite : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    // Nodes share two cores with the planner and other tests: OpenMP threads that spin while
    // waiting make an oversubscribed backbone crawl (tens of seconds per step), so they sleep.
    ::setenv("OMP_WAIT_POLICY", "PASSIVE", 0);
    dir_ = new TempDir();
    data_ = (dir_->path() / "office").string();
    const auto r = run_command(std::string(UNIWM_CLI) + " sim generate --style office --trajectories 3 --seed 5 --out " + data_ + " 2>&1");
    ASSERT_EQ(r.exit_code, 0) << r.out;
    reference_ = dir_->path() / "reference";
    const auto ref = run_command(std::string(UNIWM_CLI) + " navigate " + reference_args(data_, reference_) + " --threads 1 --no-prefix-reuse 2>&1");
    ASSERT_EQ(ref.exit_code, 0) << ref.out;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override {
    static int index = 0;
    domain_ = unique_domain(index++);
    work_ = std::make_unique<TempDir>();
  }
  void TearDown() override {
    // A failed test leaves every node's last words in the log: a flake seen once in CI can then
    // be read afterwards (which half of a secure handshake stalled, which server saw what).
    if (HasFailure()) std::cerr << last_words();
    nodes_.clear();
    run_command("/usr/bin/fastdds shm clean > /dev/null 2>&1");
  }

  // Every node process of the test and its pid, for a failure message to name them.
  std::string who() const {
    std::string out;
    for (const auto& n : nodes_) out += n->describe() + "\n";
    return out;
  }

  // The tail of every node's output, headed by the node and its pid.
  std::string last_words(std::size_t max_chars = 3000) const {
    std::string out;
    for (const auto& n : nodes_) {
      const std::string o = n->output();
      out += "----- " + n->describe() + " (last " + std::to_string(std::min(o.size(), max_chars)) + " chars)\n";
      out += o.size() > max_chars ? o.substr(o.size() - max_chars) : o;
      out += "\n";
    }
    return out;
  }

  inline static TempDir* dir_ = nullptr;
  inline static std::string data_;
  inline static std::filesystem::path reference_;
  int domain_ = 0;
  std::unique_ptr<TempDir> work_;
  std::vector<std::unique_ptr<NodeProcess>> nodes_;
};

}  // namespace uniwm::test
