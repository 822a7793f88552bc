// The distributed system across hosts: each node in a network namespace of its own, with its
// own address on one Ethernet segment (tests/net/hosts.sh), found through a Fast DDS discovery
// server on another host, configured with deploy/fastdds/multi_host.xml as a user would (the
// server's address put in). Episodes must be those of the in-process rollout, also under packet
// loss, bandwidth limits, a partition of a host mid-episode, and a host's node killed and
// started again on another host. Skipped where the machine cannot build namespaces (not root).
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "../components/episodes.h"
#include "../components/node_process.h"
#include "../components/reference_run.h"
#include "../test_util.h"
#include "network.h"

namespace uniwm::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;


// Which host runs what.
enum Host { kDiscovery = 1, kBackbone = 2, kMemory = 3, kTokenizer = 4, kLogger = 5, kGateway = 6, kPlanner = 7, kSpare = 8, kHosts = 8 };

class MultiHost : public NodeSuite {
 protected:
  static void SetUpTestSuite() {
    skip_ = Network::unavailable();
    if (skip_.empty()) NodeSuite::SetUpTestSuite();
  }

  void SetUp() override {
    if (!skip_.empty()) GTEST_SKIP() << skip_;
    NodeSuite::SetUp();
    static int networks = 0;
    net_ = std::make_unique<Network>("n" + std::to_string(::getpid() % 100000) + std::to_string(networks++ % 100), kHosts);
    ASSERT_TRUE(net_->up()) << net_->error();
    // deploy/fastdds/multi_host.xml with the discovery server's address in place of 127.0.0.1.
    std::string xml = read_bytes(std::string(UNIWM_SOURCE_DIR) + "/deploy/fastdds/multi_host.xml");
    const std::string placeholder = "<address>127.0.0.1</address>";
    ASSERT_NE(xml.find(placeholder), std::string::npos);
    xml.replace(xml.find(placeholder), placeholder.size(), "<address>" + Network::address(kDiscovery) + "</address>");
    profiles_ = work_->path() / "multi_host.xml";
    write_bytes(profiles_, xml);
    auto& server = spawn(kDiscovery, {"/usr/bin/fast-discovery-server", "-i", "0", "-l", Network::address(kDiscovery), "-p", "11811"}, "discovery.log");
    ASSERT_TRUE(server.wait_for_output("Server is running", std::chrono::seconds(10))) << server.output();
  }
  void TearDown() override {
    nodes_.clear();
    net_.reset();
    NodeSuite::TearDown();
  }

  static std::string common_args(const fs::path& out) { return reference_args(data_, out); }
  std::vector<std::string> dds_args() const { return {"--domain", std::to_string(domain_), "--profiles", profiles_.string()}; }

  NodeProcess& spawn(int host, const std::vector<std::string>& argv, const std::string& log) {
    nodes_.push_back(std::make_unique<NodeProcess>(net_->on(host, argv), work_->path() / log));
    EXPECT_TRUE(nodes_.back()->started());
    return *nodes_.back();
  }
  NodeProcess& start(int host, const std::string& node, std::vector<std::string> extra, const std::string& log) {
    std::vector<std::string> argv = {kNodes + "/uniwm-" + node};
    if (node != "logger" && node != "gateway") argv.insert(argv.end(), {"--model", kModel});
    for (auto& a : dds_args()) argv.push_back(a);
    for (auto& a : extra) argv.push_back(a);
    NodeProcess& p = spawn(host, argv, log);
    EXPECT_TRUE(p.wait_for_output("serving", std::chrono::seconds(30))) << p.output();
    return p;
  }
  // The three services `uniwm navigate --remote` needs, each on its own host.
  void start_services() {
    start(kBackbone, "backbone", {"--threads", "1"}, "backbone.log");
    start(kMemory, "memory", {"--log", memory_log().string()}, "memory.txt");
    start(kTokenizer, "tokenizer", {}, "tokenizer.log");
  }
  fs::path memory_log() const { return work_->path() / "memory.log"; }
  NodeProcess& navigate(const fs::path& out) {
    std::vector<std::string> argv = {UNIWM_CLI, "navigate", "--remote", "--discovery-timeout", "30", "--resend-after", "3"};
    std::istringstream words(common_args(out));
    for (std::string w; words >> w;) argv.push_back(w);
    for (auto& a : dds_args()) argv.push_back(a);
    return spawn(kPlanner, argv, out.filename().string() + ".log");
  }
  static double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  // Runs the episodes on the planner's host and expects the in-process ones; returns seconds.
  double navigate_and_compare(const std::string& name) {
    const auto t0 = std::chrono::steady_clock::now();
    const fs::path out = work_->path() / name;
    NodeProcess& nav = navigate(out);
    EXPECT_TRUE(nav.wait_exit(std::chrono::seconds(200))) << nav.output();
    EXPECT_EQ(nav.exit_code(), 0) << nav.output();
    expect_same_as_reference(out);
    return seconds_since(t0);
  }
  bool wait_for_appends(int records, std::chrono::seconds timeout) const {
    const auto end = std::chrono::steady_clock::now() + timeout;
    std::uintmax_t last = 0;
    int grew = 0;
    while (std::chrono::steady_clock::now() < end) {
      std::error_code ec;
      const auto size = fs::file_size(memory_log(), ec);
      if (!ec && size > last && ++grew > records) return true;
      if (!ec) last = std::max(last, size);
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  }
  void expect_same_as_reference(const fs::path& out) const {
    const auto got = episodes_of(out), want = episodes_of(reference_);
    ASSERT_EQ(got.size(), want.size()) << out;
    for (std::size_t i = 0; i < got.size(); ++i) EXPECT_EQ(got[i], want[i]) << "episode " << i;
  }

  inline static std::string skip_;
  std::unique_ptr<Network> net_;
  fs::path profiles_;
};

TEST_F(MultiHost, SixNodesOnSixHostsServeTheInProcessEpisodesAndAGatewayClient) {
  const fs::path recording = work_->path() / "recording";
  start(kLogger, "logger", {"--out", recording.string()}, "logger.log");
  start(kGateway, "gateway", {"--out", (work_->path() / "octomaps").string()}, "gateway.log");
  start_services();
  start(kPlanner, "planner", {"--serve"}, "planner.log");
  const auto before = net_->bytes(kBackbone);
  const double seconds = navigate_and_compare("remote");
  // The extracted K/V crossed the backbone host's link (not shared memory between namespaces);
  // the requests came in over it (fused memory comes back by reference, so they are small).
  const auto after = net_->bytes(kBackbone);
  EXPECT_GT(after.second - before.second, 1'000'000) << "bytes the backbone's host sent";
  EXPECT_GT(after.first - before.first, 10'000) << "bytes the backbone's host received";
  std::cout << "episodes across hosts: " << seconds << " s; backbone host sent " << after.second - before.second << " and received "
            << after.first - before.first << " bytes\n";

  // An outside client on the planner's host asks the gateway (host 6) for a navigation.
  std::string dds;
  for (const auto& a : dds_args()) dds += " " + a;
  const auto want = episodes_of(reference_)[0];
  const auto r = run_command(net_->shell_on(kPlanner, std::string(UNIWM_CLI) + " request --json --timeout 90" + dds + " --data " + data_ +
                                                          " --trajectory " + want["trajectory"].get<std::string>() +
                                                          " --max-steps 8 --memory intra+cross 2>/dev/null"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const json got = json::parse(r.out);
  ASSERT_EQ(got["poses"].size(), want["predicted"].size());
  for (std::size_t i = 0; i < got["poses"].size(); ++i)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(got["poses"][i][k].get<double>(), want["predicted"][i][k].get<double>(), 1e-9) << "pose " << i;
  // The logger on host 5 recorded the traffic it heard over the network.
  std::uintmax_t recorded = 0;
  for (int i = 0; i < 100 && recorded < 100'000; ++i, std::this_thread::sleep_for(std::chrono::milliseconds(50)))
    for (const auto& f : fs::recursive_directory_iterator(recording))
      if (f.is_regular_file()) recorded = std::max(recorded, f.file_size());
  EXPECT_GT(recorded, 100'000u) << "bytes in the logger's recording";
}

TEST_F(MultiHost, PacketLossOfOneAndFivePercentOnEveryLinkLeavesTheEpisodesUnchanged) {
  start_services();
  // The same nodes without loss first: the time each fault costs is measured against it.
  std::cout << "no fault: " << navigate_and_compare("loss0") << " s\n";
  for (int percent : {1, 5}) {
    for (int host = kBackbone; host <= kPlanner; ++host) ASSERT_TRUE(net_->loss(host, percent));
    const double seconds = navigate_and_compare("loss" + std::to_string(percent));
    std::cout << percent << " % loss on every link: " << seconds << " s\n";
  }
}

TEST_F(MultiHost, BandwidthLimitsOnTheBackboneAndMemoryLinksLeaveTheEpisodesUnchanged) {
  start_services();
  for (const std::string rate : {"1gbit", "100mbit"}) {
    for (int host : {kBackbone, kMemory, kPlanner}) ASSERT_TRUE(net_->rate(host, rate));
    const double seconds = navigate_and_compare("rate" + rate);
    std::cout << rate << " on the backbone's, memory's and planner's links: " << seconds << " s\n";
  }
}

TEST_F(MultiHost, AMemoryHostCutOffForSixSecondsMidEpisodeRejoinsAndTheEpisodesAreUnchanged) {
  start_services();
  const fs::path out = work_->path() / "partition";
  const auto t0 = std::chrono::steady_clock::now();
  NodeProcess& nav = navigate(out);
  ASSERT_TRUE(wait_for_appends(2, std::chrono::seconds(90))) << nav.output();
  ASSERT_TRUE(net_->link(kMemory, false));
  std::this_thread::sleep_for(std::chrono::seconds(6));
  ASSERT_TRUE(net_->link(kMemory, true));
  ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(200))) << nav.output();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  std::cout << "memory host cut off for 6 s: " << seconds_since(t0) << " s\n";
  expect_same_as_reference(out);
}

TEST_F(MultiHost, ABackboneHostKilledMidEpisodeIsReplacedOnAnotherHost) {
  NodeProcess& backbone = start(kBackbone, "backbone", {"--threads", "1"}, "backbone.log");
  start(kMemory, "memory", {"--log", memory_log().string()}, "memory.txt");
  start(kTokenizer, "tokenizer", {}, "tokenizer.log");
  const fs::path out = work_->path() / "failover";
  const auto t0 = std::chrono::steady_clock::now();
  NodeProcess& nav = navigate(out);
  ASSERT_TRUE(wait_for_appends(2, std::chrono::seconds(90))) << nav.output();
  // The whole host goes: every process in its namespace.
  backbone.kill_hard();
  EXPECT_TRUE(nav.wait_for_output("backbone: no live server any more", std::chrono::seconds(30))) << nav.output();
  start(kSpare, "backbone", {"--threads", "1"}, "backbone2.log");
  ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(200))) << nav.output();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  std::cout << "backbone host killed, replaced on another: " << seconds_since(t0) << " s\n";
  expect_same_as_reference(out);
}

}  // namespace
}  // namespace uniwm::test
