// The distributed system end to end: real node processes (uniwm-backbone, uniwm-memory,
// uniwm-tokenizer) on loopback with a domain id of their own, driven by `uniwm navigate
// --remote`. Results must be bit-identical to the in-process rollout, also when the backbone
// or the memory store is killed mid-episode and replaced; bad requests get error replies and
// leave the nodes serving.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "../test_util.h"
#include "components/common/conversions.h"
#include "components/common/remote_components.h"
#include "memory/memory_log.h"
#include "recording/mcap.h"
#include <fastdds/rtps/common/SerializedPayload.h>
#include "UniwmPubSubTypes.h"
#include <algorithm>
#include <atomic>
#include <cstring>
#include <ctime>
#include <iostream>
#include <map>
#include <mutex>
#include <thread>
#include <random>
#include <set>
#include <sstream>
#include "episodes.h"
#include "reference_run.h"
#include "node_process.h"
#include "planner/action_prompt.h"
#include "planner/model_bundle.h"

namespace uniwm::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

const std::string kProfiles = std::string(UNIWM_SOURCE_DIR) + "/deploy/fastdds/loopback.xml";

class Distributed : public NodeSuite {
 protected:
  static std::string common_args(const fs::path& out, const std::string& data = data_, int episodes = 2) {
    return reference_args(data, out, episodes);
  }
  std::vector<std::string> dds_args() const {
    return {"--domain", std::to_string(domain_), "--profiles", kProfiles};
  }
  // Starts a node without waiting for it to serve.
  NodeProcess& launch(const std::string& node, std::vector<std::string> extra, const std::string& log) {
    std::vector<std::string> argv = {kNodes + "/uniwm-" + node};
    if (node != "logger" && node != "gateway") argv.insert(argv.end(), {"--model", kModel});
    for (auto& a : dds_args()) argv.push_back(a);
    for (auto& a : extra) argv.push_back(a);
    nodes_.push_back(std::make_unique<NodeProcess>(argv, work_->path() / log));
    NodeProcess& p = *nodes_.back();
    EXPECT_TRUE(p.started());
    return p;
  }
  NodeProcess& start(const std::string& node, std::vector<std::string> extra, const std::string& log) {
    NodeProcess& p = launch(node, std::move(extra), log);
    EXPECT_TRUE(p.wait_for_output("serving", std::chrono::seconds(20))) << p.output();
    return p;
  }
  // The three services a rollout needs: backbone (one thread), memory store (logging its
  // appends to memory.log) and tokenizer.
  struct Services {
    NodeProcess& backbone;
    NodeProcess& store;
    fs::path memory_log;
  };
  Services start_services() {
    NodeProcess& backbone = start("backbone", {"--threads", "1"}, "backbone.log");
    const fs::path log = work_->path() / "memory.log";
    NodeProcess& store = start("memory", {"--log", log.string()}, "memory.log.txt");
    start("tokenizer", {}, "tokenizer.log");
    return {backbone, store, log};
  }
  NodeProcess& navigate(const fs::path& out, const std::vector<std::string>& extra = {}, const std::string& args = "") {
    std::vector<std::string> argv = {UNIWM_CLI, "navigate", "--remote", "--resend-after", "3"};
    if (std::find(extra.begin(), extra.end(), "--discovery-timeout") == extra.end()) argv.insert(argv.end(), {"--discovery-timeout", "20"});
    std::istringstream words(args.empty() ? common_args(out) : args);
    for (std::string w; words >> w;) argv.push_back(w);
    for (auto& a : dds_args()) argv.push_back(a);
    for (auto& a : extra) argv.push_back(a);
    nodes_.push_back(std::make_unique<NodeProcess>(argv, work_->path() / "navigate.log"));
    return *nodes_.back();
  }
  // Waits until the memory log holds at least `records` appends (file grew that many times).
  bool wait_for_appends(const fs::path& log, int records, std::chrono::seconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    std::uintmax_t last = 0;
    int grew = 0;
    while (std::chrono::steady_clock::now() < end) {
      std::error_code ec;
      const auto size = fs::file_size(log, ec);
      if (!ec && size > last) {
        // The first record is the episode's reset (small); appends follow.
        ++grew;
        last = size;
        if (grew > records) return true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  }
  void expect_same_as_reference(const fs::path& out, const fs::path& reference = reference_) {
    const auto got = episodes_of(out), want = episodes_of(reference);
    ASSERT_EQ(got.size(), want.size());
    for (std::size_t i = 0; i < got.size(); ++i) EXPECT_EQ(got[i], want[i]) << "episode " << i;
    EXPECT_EQ(read_bytes(out / ("imagination_office.png")), read_bytes(reference / "imagination_office.png"));
  }
  // The shared-memory ports a process has mapped that are some participant's unicast ports in
  // this domain (not the shared discovery ports).
  std::set<int> unicast_ports_mapped_by(pid_t pid) const {
    std::set<int> ports;
    std::ifstream maps("/proc/" + std::to_string(pid) + "/maps");
    const int base = 7400 + 250 * domain_;
    for (std::string line; std::getline(maps, line);) {
      const auto at = line.find("/fastrtps_port");
      if (at == std::string::npos) continue;
      const int port = std::atoi(line.c_str() + at + 14);
      if (port >= base + 10 && port < base + 250) ports.insert(port);
    }
    return ports;
  }

};

// A server asked to wait for a recorder serves only once one has matched its answers, rejoining
// the domain with a new participant while none has (the repair of an authentication that stalled
// for good between it and the logger); the recording then holds its answers. Without a recorder
// it gives up at --discovery-timeout, naming what it waited for.
TEST_F(Distributed, AServerWaitingForARecorderServesOnceOneMatchesAndRejoinsUntilThen) {
  NodeProcess& alone = launch("tokenizer", {"--wait-recorders", "1", "--discovery-timeout", "2"}, "alone.log");
  ASSERT_TRUE(alone.wait_exit(std::chrono::seconds(30))) << alone.output();
  EXPECT_EQ(alone.exit_code(), 1) << alone.output();
  EXPECT_NE(alone.output().find("1 recorder(s) asked for (--wait-recorders), 0 matched on domain " + std::to_string(domain_) + " within 2 s"),
            std::string::npos)
      << alone.output();
  EXPECT_EQ(alone.output().find("serving"), std::string::npos) << alone.output();

  NodeProcess& backbone = launch("backbone", {"--threads", "1", "--wait-recorders", "1", "--discovery-timeout", "60"}, "backbone.log");
  ASSERT_TRUE(backbone.wait_for_output("rejoining the domain with a new participant", std::chrono::seconds(40))) << backbone.output();
  EXPECT_EQ(backbone.output().find("serving"), std::string::npos) << backbone.output();
  const fs::path rec = work_->path() / "recording";
  NodeProcess& logger = start("logger", {"--out", rec.string()}, "logger.log");
  ASSERT_TRUE(backbone.wait_for_output("serving", std::chrono::seconds(30))) << backbone.output();
  EXPECT_NE(backbone.output().find("1 recorder(s) matched"), std::string::npos) << backbone.output();
  start("memory", {"--log", (work_->path() / "memory.log").string(), "--wait-recorders", "1"}, "memory.log.txt");
  start("tokenizer", {"--wait-recorders", "1"}, "tokenizer.log");
  const fs::path out = work_->path() / "remote";
  NodeProcess& nav = navigate(out, {"--wait-recorders", "1"});
  ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(120))) << nav.output();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  expect_same_as_reference(out);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  logger.stop();
  const auto mcap = recording::read_mcap(rec / "uniwm.mcap");
  std::map<std::string, int> per_topic;
  for (const auto& m : mcap.messages) ++per_topic[mcap.channels.at(m.channel_id).topic];
  EXPECT_GT(per_topic["rr/uniwm/backboneKv"], 0);
  EXPECT_GT(per_topic["rr/uniwm/backboneReply"], 0);
  EXPECT_GT(per_topic["rr/uniwm/tokenizerReply"], 0);
}

// A planner that waits for a recorder which does not come rejoins the domain with a new
// participant (the repair of an authentication that stalled for good), finds its servers again,
// and records every step once the recorder is there.
TEST_F(Distributed, APlannerWhoseRecorderNeverMatchesRejoinsTheDomainAndRecordsEveryStep) {
  start_services();
  const fs::path out = work_->path() / "remote";
  NodeProcess& nav = navigate(out, {"--wait-recorders", "1", "--discovery-timeout", "60"});
  ASSERT_TRUE(nav.wait_for_output("rejoining the domain with a new participant", std::chrono::seconds(40))) << nav.output();
  const fs::path rec = work_->path() / "recording";
  NodeProcess& logger = start("logger", {"--out", rec.string()}, "logger.log");
  ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(120))) << nav.output();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  expect_same_as_reference(out);
  const std::string said = nav.output();
  auto count = [&](const std::string& text) {
    int n = 0;
    for (auto at = said.find(text); at != std::string::npos; at = said.find(text, at + 1)) ++n;
    return n;
  };
  EXPECT_GE(count("found uniwm-backbone"), 2) << said;  // joined, then rejoined
  EXPECT_GE(count("found uniwm-memory"), 2) << said;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  logger.stop();
  const auto mcap = recording::read_mcap(rec / "uniwm.mcap");
  std::size_t steps = 0, recorded = 0;
  for (const auto& e : episodes_of(out)) steps += e["actions"].size();
  for (const auto& m : mcap.messages) recorded += mcap.channels.at(m.channel_id).topic == "uniwm/trajectory";
  EXPECT_GT(steps, 0u);
  EXPECT_EQ(recorded, steps);
}

TEST_F(Distributed, RolloutIsBitIdenticalToInProcessRecordedToMcapAndReplayed) {
  const fs::path rec = work_->path() / "recording";
  NodeProcess& logger = start("logger", {"--out", rec.string()}, "logger.log");
  const fs::path octomaps = work_->path() / "octomaps";
  start("gateway", {"--out", octomaps.string()}, "gateway.log");
  NodeProcess& backbone = start("backbone", {"--threads", "1"}, "backbone.log");
  NodeProcess& store = start("memory", {"--log", (work_->path() / "memory.log").string()}, "memory.log.txt");
  start("tokenizer", {}, "tokenizer.log");
  const fs::path out = work_->path() / "remote";
  NodeProcess& nav = navigate(out, {"--wait-recorders", "1"});  // the recording must start with the first request
  ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(90))) << nav.output();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  expect_same_as_reference(out);
  const auto eps = episodes_of(out);
  ASSERT_FALSE(eps.empty());
  EXPECT_FALSE(eps[0]["imagined"].empty());

  // The recording: stop the logger cleanly, then read the file back twice.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  logger.stop();
  EXPECT_EQ(logger.exit_code(), 0) << logger.output();
  const auto mcap = recording::read_mcap(rec / "uniwm.mcap");
  std::map<std::string, int> per_topic;
  std::size_t steps = 0;
  for (const auto& e : eps) steps += e["actions"].size();
  for (const auto& m : mcap.messages) ++per_topic[mcap.channels.at(m.channel_id).topic];
  EXPECT_EQ(per_topic["uniwm/trajectory"], static_cast<int>(steps));
  EXPECT_EQ(per_topic["rt/uniwm/pose"], static_cast<int>(steps));
  std::size_t imagined = 0;
  for (const auto& e : eps)
    for (const auto& codes : e["imagined"]) imagined += !codes.empty();
  EXPECT_GT(imagined, 0u);
  EXPECT_EQ(per_topic["rt/uniwm/imagined_view"], static_cast<int>(imagined));
  EXPECT_EQ(per_topic["uniwm/episode"], static_cast<int>(2 * eps.size()));
  // K/V on the wire: extract replies and fuse requests only. The store answers with fusion plans
  // and the backbone gets each fused memory as parts of K/V it extracted itself.
  EXPECT_GT(per_topic["rr/uniwm/backboneKv"], 0);
  EXPECT_GT(per_topic["rq/uniwm/memoryKv"], 0);
  EXPECT_EQ(per_topic["rr/uniwm/memoryKv"], 0);
  EXPECT_EQ(per_topic["rq/uniwm/backboneKv"], 0);
  for (const auto& [id, ch] : mcap.channels) {
    EXPECT_EQ(ch.message_encoding, "cdr");
    EXPECT_EQ(mcap.schemas.at(ch.schema_id).encoding, "omgidl");
  }
  // The first trajectory record, deserialized from the recorded bytes, is the first step.
  for (const auto& m : mcap.messages) {
    if (mcap.channels.at(m.channel_id).topic != "uniwm/trajectory") continue;
    eprosima::fastrtps::rtps::SerializedPayload_t payload(static_cast<uint32_t>(m.data.size()));
    std::memcpy(payload.data, m.data.data(), m.data.size());
    payload.length = static_cast<uint32_t>(m.data.size());
    uniwm::msg::TrajectoryRecord r;
    ASSERT_TRUE(uniwm::msg::TrajectoryRecordPubSubType().deserialize(&payload, &r));
    EXPECT_EQ(r.step(), 0);
    EXPECT_EQ(r.episode(), eps[0]["episode"].get<std::uint64_t>());
    break;
  }
  const std::string text = read_bytes(rec / "trajectory.log");
  EXPECT_NE(text.find("episode"), std::string::npos);
  EXPECT_NE(text.find("step 0"), std::string::npos);

  // The gateway wrote one OctoMap per episode and published its statistics.
  for (const auto& e : eps)
    EXPECT_TRUE(fs::exists(octomaps / (std::to_string(e["episode"].get<std::uint64_t>()) + ".bt"))) << e["episode"];
  EXPECT_GE(per_topic["uniwm/diagnostics"], static_cast<int>(eps.size()));

  // Replay republishes the recorded samples byte for byte with their types: record the replay.
  {
    const fs::path rec2 = work_->path() / "replayed";
    NodeProcess& logger2 = start("logger", {"--out", rec2.string()}, "logger2.log");
    const auto r = run_command(std::string(UNIWM_CLI) + " replay " + (rec / "uniwm.mcap").string() +
                               " --rate 0 --wait 15 --topics uniwm/trajectory uniwm/episode rt/uniwm/pose --domain " +
                               std::to_string(domain_) + " --profiles " + kProfiles + " 2>&1");
    ASSERT_EQ(r.exit_code, 0) << r.out;
    std::this_thread::sleep_for(std::chrono::milliseconds(800));
    logger2.stop();
    const auto again = recording::read_mcap(rec2 / "uniwm.mcap");
    auto payloads = [](const recording::McapFile& f, const std::string& topic) {
      std::vector<std::vector<std::uint8_t>> v;
      for (const auto& m : f.messages)
        if (f.channels.at(m.channel_id).topic == topic) v.push_back(m.data);
      return v;
    };
    for (const char* t : {"uniwm/trajectory", "uniwm/episode", "rt/uniwm/pose"})
      EXPECT_EQ(payloads(again, t), payloads(mcap, t)) << t;
    const std::string bytes = read_bytes(rec / "uniwm.mcap");
    write_bytes(work_->path() / "cut.mcap", bytes.substr(0, bytes.size() / 2));
    const auto bad = run_command(std::string(UNIWM_CLI) + " replay " + (work_->path() / "cut.mcap").string() + " --domain " +
                                 std::to_string(domain_) + " --profiles " + kProfiles + " 2>&1");
    // A recording cut in half (as a killed logger leaves it) replays up to the cut, and says so.
    EXPECT_EQ(bad.exit_code, 0) << bad.out;
    EXPECT_NE(bad.out.find("the recording was cut"), std::string::npos) << bad.out;
    EXPECT_NE(bad.out.find("cut.mcap"), std::string::npos) << bad.out;
    EXPECT_EQ(bad.out.find("replayed " + std::to_string(mcap.messages.size()) + " "), std::string::npos) << bad.out;
  }

  // --verify: the recorded requests into fresh backbone and memory nodes give the recorded replies.
  backbone.stop();
  store.stop();
  NodeProcess& fresh_backbone = start("backbone", {"--threads", "1"}, "backbone-fresh.log");  // K/V bits may depend on the thread count
  NodeProcess& fresh_store = start("memory", {"--log", (work_->path() / "fresh-memory.log").string()}, "memory-fresh.log.txt");
  {
    const auto v = run_command(std::string(UNIWM_CLI) + " replay " + (rec / "uniwm.mcap").string() + " --verify --timeout 30 --domain " +
                               std::to_string(domain_) + " --profiles " + kProfiles + " 2>&1");
    EXPECT_EQ(v.exit_code, 0) << v.out;
    std::cout << v.out;
    EXPECT_NE(v.out.find(" 0 different"), std::string::npos) << v.out;
    EXPECT_EQ(v.out.find("verified 0 requests"), std::string::npos) << v.out;
  }
  // A recorder that joined late lacks the first requests, among them extracts that later
  // requests name by reference: those are skipped, never reported as differences.
  {
    const fs::path late = work_->path() / "late.mcap";
    {
      recording::McapWriter w(late);
      std::map<std::uint16_t, std::uint16_t> schema_ids, channel_ids;
      for (const auto& [id, sc] : mcap.schemas) schema_ids[id] = w.add_schema(sc.name, sc.encoding, sc.data);
      for (const auto& [id, ch] : mcap.channels)
        channel_ids[id] = w.add_channel(schema_ids.at(ch.schema_id), ch.topic, ch.message_encoding, ch.metadata);
      int requests = 0;
      for (const auto& m : mcap.messages) {
        if (mcap.channels.at(m.channel_id).topic == "rq/uniwm/backboneRequest") ++requests;
        if (requests <= 3) continue;  // the first three backbone requests and all before them are missing
        recording::McapMessage copy = m;
        copy.channel_id = channel_ids.at(m.channel_id);
        w.write(copy);
      }
      w.close();
    }
    fresh_backbone.stop();  // nodes that never saw the missing requests
    fresh_store.stop();
    start("backbone", {"--threads", "1"}, "backbone-late.log");
    start("memory", {"--log", (work_->path() / "late-memory.log").string()}, "memory-late.log.txt");
    const auto v = run_command(std::string(UNIWM_CLI) + " replay " + late.string() + " --verify --timeout 30 --domain " +
                               std::to_string(domain_) + " --profiles " + kProfiles + " 2>&1");
    EXPECT_EQ(v.exit_code, 0) << v.out;
    std::cout << v.out;
    EXPECT_NE(v.out.find(" 0 different"), std::string::npos) << v.out;
    EXPECT_EQ(v.out.find(" 0 skipped"), std::string::npos) << v.out;
  }

  // Foxglove's own reader agrees.
  const std::string modules = UNIWM_NODE_MODULES;
  if (!fs::exists(modules + "/@mcap/core")) GTEST_SKIP() << "@mcap/core is not installed in " << modules;
  const auto js = run_command("NODE_PATH=" + modules + " node " + std::string(UNIWM_SOURCE_DIR) + "/tests/components/mcap_read.js " +
                              (rec / "uniwm.mcap").string() + " 2>&1");
  ASSERT_EQ(js.exit_code, 0) << js.out;
  const json summary = json::parse(js.out);
  EXPECT_TRUE(summary["dataEnd"].get<bool>());
  EXPECT_TRUE(summary["footer"].get<bool>());
  EXPECT_EQ(summary["messages"]["uniwm/trajectory"].get<int>(), static_cast<int>(steps));
  EXPECT_EQ(summary["channels"].size(), mcap.channels.size());
}

TEST_F(Distributed, BackboneKilledMidEpisodeIsReplacedAndTheResultIsUnchanged) {
  const Services services = start_services();
  NodeProcess& backbone = services.backbone;
  const fs::path log = services.memory_log;
  const fs::path out = work_->path() / "remote";
  NodeProcess& nav = navigate(out);
  ASSERT_TRUE(wait_for_appends(log, 2, std::chrono::seconds(60))) << nav.output();
  backbone.kill_hard();
  // Liveliness (1 s lease) tells the planner its backbone is gone before a replacement exists.
  // The wait is generous: under `ctest -j 2` the other test's training shares both cores.
  EXPECT_TRUE(nav.wait_for_output("backbone: no live server any more", std::chrono::seconds(20))) << nav.output();
  ASSERT_FALSE(nav.wait_exit(std::chrono::milliseconds(10))) << "the episode ended before the backbone was replaced";
  start("backbone", {"--threads", "2"}, "backbone2.log");  // another thread count on purpose
  ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(90))) << nav.output();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  // The new backbone holds none of the K/V the fused memory refers to: it came in full.
  EXPECT_NE(nav.output().find("sending the memory in full"), std::string::npos) << nav.output();
  // Both backbones reused the episode's prompt prefix (the new one after rebuilding it), and the
  // episodes are still the in-process ones, computed without any reuse.
  const std::string said = nav.output();
  const auto first = said.find("reuses the episode's prompt prefix");
  ASSERT_NE(first, std::string::npos) << said;
  EXPECT_NE(said.find("reuses the episode's prompt prefix", said.find("no live server any more")), std::string::npos) << said;
  expect_same_as_reference(out);
}

TEST_F(Distributed, MemoryStoreKilledAndRestartedRecoversEveryAcknowledgedEntry) {
  const Services services = start_services();
  NodeProcess& store = services.store;
  const fs::path log = services.memory_log;
  const fs::path out = work_->path() / "remote";
  NodeProcess& nav = navigate(out);
  ASSERT_TRUE(wait_for_appends(log, 2, std::chrono::seconds(60))) << nav.output();
  store.kill_hard();
  ASSERT_FALSE(nav.wait_exit(std::chrono::milliseconds(300))) << "the episode ended before the store was restarted";
  NodeProcess& again = start("memory", {"--log", log.string()}, "memory2.log.txt");
  EXPECT_NE(again.output().find("recovered"), std::string::npos);
  EXPECT_EQ(again.output().find("recovered 0 entries"), std::string::npos) << again.output();
  ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(90))) << nav.output();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  expect_same_as_reference(out);
}

// Fast DDS 2.9 hands a node restarted after SIGKILL its predecessor's participant id, and with
// it the same shared-memory ports: it unlinks the dead segments and creates new ones under the
// same names, while a long-lived peer keeps writing into its mapping of the deleted ones (no
// request ever arrives; see components/common/shm_ports.h). A restarted node must listen on
// ports of its own.
TEST_F(Distributed, ARestartedNodeNeverTakesTheSharedMemoryPortsOfItsKilledPredecessor) {
  std::set<int> before;
  for (int round = 0; round < 3; ++round) {
    NodeProcess& node = start("tokenizer", {}, "tokenizer" + std::to_string(round) + ".log");
    const std::set<int> ports = unicast_ports_mapped_by(node.pid());
    ASSERT_EQ(ports.size(), 2u) << "metatraffic and user unicast ports of one participant";
    for (int port : ports) EXPECT_EQ(before.count(port), 0u) << "port " << port << " of a killed predecessor taken again";
    before.insert(ports.begin(), ports.end());
    node.kill_hard();
  }
}

// Kill and restart the backbone, the memory store and the tokenizer at random (seeded) times
// while the planner runs its episodes with shared memory on: every restart must be survived,
// and the episodes must be those of the in-process run. The stall this guards against ("no
// reply to request N within 120 s", with a restarted server on its predecessor's shared-memory
// port) was reported for such schedules; docs/RELIABILITY.md says what reproduced here.
TEST_F(Distributed, RepeatedRandomRestartsUnderLoadNeverStallThePlanner) {
  const fs::path log = work_->path() / "memory.log";
  std::map<std::string, std::vector<std::string>> args = {
      {"backbone", {"--threads", "1"}}, {"memory", {"--log", log.string()}}, {"tokenizer", {}}};
  std::map<std::string, NodeProcess*> live;
  int generation = 0;
  auto launch = [&](const std::string& node) { live[node] = &start(node, args[node], node + std::to_string(generation++) + ".log"); };
  // Twelve episodes: enough steps for ten restarts at these intervals (about 1.2 s each).
  const std::string data = (work_->path() / "office").string();
  const auto gen = run_command(std::string(UNIWM_CLI) + " sim generate --style office --trajectories 12 --seed 5 --out " + data + " 2>&1");
  ASSERT_EQ(gen.exit_code, 0) << gen.out;
  const fs::path reference = work_->path() / "reference", out = work_->path() / "remote";
  const auto ref = run_command(std::string(UNIWM_CLI) + " navigate " + common_args(reference, data, 12) + " --threads 1 2>&1");
  ASSERT_EQ(ref.exit_code, 0) << ref.out;
  for (const auto& [node, a] : args) launch(node);
  NodeProcess& nav = navigate(out, {}, common_args(out, data, 12));
  std::mt19937 rng(20261215);
  std::uniform_real_distribution<double> every(0.3, 1.0), pause(0.1, 0.8);
  const std::vector<std::string> victims = {"backbone", "memory", "tokenizer"};
  int restarts = 0;
  const auto ms = [](double s) { return std::chrono::milliseconds(static_cast<int>(s * 1000)); };
  while (restarts < 10 && !nav.wait_exit(ms(every(rng)))) {
    const std::string victim = victims[rng() % victims.size()];
    live[victim]->kill_hard();
    std::this_thread::sleep_for(ms(pause(rng)));
    launch(victim);
    ++restarts;
  }
  ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(100))) << "stalled after " << restarts << " restarts:\n" << nav.output();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  EXPECT_GE(restarts, 6) << "the episodes ended before enough restarts happened";
  expect_same_as_reference(out, reference);
}

using MemoryClient = components::ServiceClient<uniwm::msg::MemoryRequestPubSubType, uniwm::msg::MemoryReplyPubSubType>;
using MemoryServer = components::ServiceServer<uniwm::msg::MemoryRequestPubSubType, uniwm::msg::MemoryReplyPubSubType>;

components::ParticipantOptions in_process_options(int domain, const std::string& name) {
  components::ParticipantOptions o;
  o.domain = domain;
  o.name = name;
  o.profiles_file = kProfiles;
  return o;
}

// The events a client logs (re-issues, lost servers), kept for a test to look at.
class ClientEvents {
 public:
  explicit ClientEvents(MemoryClient& client) {
    client.set_event_log([this](const std::string& e) {
      std::lock_guard lock(mutex_);
      events_.push_back(e);
    });
  }
  bool any(const std::string& text) const {
    std::lock_guard lock(mutex_);
    return std::any_of(events_.begin(), events_.end(), [&](const std::string& e) { return e.find(text) != std::string::npos; });
  }
  std::string lines() const {
    std::lock_guard lock(mutex_);
    std::string all;
    for (const auto& e : events_) all += e + "\n";
    return all;
  }

 private:
  mutable std::mutex mutex_;
  std::vector<std::string> events_;
};

// Runs a server's loop on a thread of its own while it is in scope.
class Serving {
 public:
  explicit Serving(MemoryServer& server) : thread_([this, &server] { server.run(stop_); }) {}
  ~Serving() {
    stop_ = true;
    thread_.join();
  }
  Serving(const Serving&) = delete;
  Serving& operator=(const Serving&) = delete;

 private:
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// A memory handler that answers each request with how many layers of K/V came with it.
MemoryServer::Answer answer_with_layer_count(const uniwm::msg::MemoryRequest&, std::vector<worldmodel::LayerKv>&& kv) {
  MemoryServer::Answer a;
  a.reply.error("layers " + std::to_string(kv.size()));
  return a;
}

// `layers` small layers of K/V as the blocks of request `id`.
std::vector<uniwm::msg::KvBlock> small_blocks(std::uint64_t id, int layers) {
  std::vector<worldmodel::LayerKv> kv;
  for (int l = 0; l < layers; ++l) {
    worldmodel::LayerKv layer{l, worldmodel::RowMatrix::Constant(2, 8, 0.5f * l), worldmodel::RowMatrix::Constant(2, 8, -0.25f * l)};
    kv.push_back(std::move(layer));
  }
  return components::to_blocks(kv, {id, 1, 0, 0, 1});
}

// A request of `client`'s with three small layers of K/V, and the options of a 20 s call.
struct SmallRequest {
  uniwm::msg::MemoryRequest rq;
  std::vector<uniwm::msg::KvBlock> blocks;
  components::CallOptions options;
};
SmallRequest small_request(MemoryClient& client) {
  SmallRequest r;
  r.rq.request_id(client.next_request_id());
  r.blocks = small_blocks(r.rq.request_id(), 3);
  r.rq.kv_blocks(3);
  r.options.timeout = std::chrono::seconds(20);
  return r;
}

// A killed server's K/V reader stays matched until its lease expires, and a reliable writer's
// bounded history cannot drain past the samples it never acknowledges: a send that runs into it
// is tried again until the history drains, not given up (the CI failure "write on
// 'rq/uniwm/memoryKv' failed" after a restart).
TEST_F(Distributed, ASendHeldUpByADeadReadersHistoryIsTriedAgainUntilItDrains) {
  const fs::path long_lease = work_->path() / "long_lease.xml";
  std::string xml = read_bytes(kProfiles);
  const std::string lease = "<leaseDuration><sec>2</sec>";
  ASSERT_NE(xml.find(lease), std::string::npos) << kProfiles;
  xml.replace(xml.find(lease), lease.size(), "<leaseDuration><sec>6</sec>");
  write_bytes(long_lease, xml);
  nodes_.push_back(std::make_unique<NodeProcess>(
      std::vector<std::string>{kNodes + "/uniwm-memory", "--model", kModel, "--domain", std::to_string(domain_), "--profiles",
                               long_lease.string(), "--name", "dead-store"},
      work_->path() / "dead.log"));
  NodeProcess& dead = *nodes_.back();
  ASSERT_TRUE(dead.wait_for_output("serving", std::chrono::seconds(20))) << dead.output();
  components::Participant participant(in_process_options(domain_, "test-client"));
  MemoryClient client(participant, "uniwm/memory");
  const ClientEvents events(client);
  ASSERT_TRUE(client.wait_for_server(std::chrono::seconds(20)));
  dead.kill_hard();
  start("memory", {}, "live.log");
  uniwm::msg::MemoryRequest rq;
  rq.request_id(client.next_request_id());
  rq.op(uniwm::msg::MEMORY_APPEND);
  rq.episode(77);
  const auto blocks = small_blocks(rq.request_id(), 40);  // more than the 32 samples of the bulk history
  rq.kv_blocks(static_cast<std::uint32_t>(blocks.size()));
  components::CallOptions o;
  o.timeout = std::chrono::seconds(40);
  o.write_patience = std::chrono::milliseconds(200);
  const auto got = client.call(rq, blocks, o);
  EXPECT_EQ(got.reply.request_id(), rq.request_id());
  EXPECT_EQ(got.reply.status(), uniwm::msg::STATUS_UNKNOWN_EPISODE) << got.reply.error();
  EXPECT_TRUE(events.any("not sent")) << "the dead reader never held the history up: the test did not test the retry";
}

// A recorder (a logger or gateway: it reads the request topic but writes no replies) that joins
// while a call waits for its answer is not a new server: the call is not re-issued, K/V blocks
// and all, at each logger restart. A real replacement still is (the failover tests above).
TEST_F(Distributed, ARecorderJoiningMidCallIsNotANewServer) {
  // The handler holds the call until the recorder has matched (and a little longer, for the
  // client to hear of it): a fixed hold let a loaded machine match the recorder only after the
  // answer, and the test then tested nothing.
  std::atomic<components::Reader<uniwm::msg::MemoryRequestPubSubType>*> joined{nullptr};
  components::Participant serving_side(in_process_options(domain_, "test-server"));
  std::atomic<int> handled{0};
  MemoryServer server(serving_side, "uniwm/test", [&](const uniwm::msg::MemoryRequest& rq, std::vector<worldmodel::LayerKv>&& kv) {
    ++handled;
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    auto recorder_matched = [&] {
      const auto* reader = joined.load();
      return reader && reader->matched() > 0;
    };
    while (std::chrono::steady_clock::now() < until && !recorder_matched()) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    return answer_with_layer_count(rq, std::move(kv));
  });
  const Serving serving(server);
  components::Participant client_side(in_process_options(domain_, "test-client"));
  MemoryClient client(client_side, "uniwm/test");
  const ClientEvents events(client);
  ASSERT_TRUE(client.wait_for_server(std::chrono::seconds(20)));
  std::unique_ptr<components::Participant> recorder;
  std::unique_ptr<components::Reader<uniwm::msg::MemoryRequestPubSubType>> recorded;
  std::thread joins([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    recorder = std::make_unique<components::Participant>(in_process_options(domain_, "test-recorder"));
    recorded = std::make_unique<components::Reader<uniwm::msg::MemoryRequestPubSubType>>(*recorder, "rq/uniwm/testRequest",
                                                                                          components::Channel::Control);
    joined = recorded.get();
  });
  auto [rq, blocks, o] = small_request(client);
  o.timeout = std::chrono::seconds(40);
  o.resend_after = std::chrono::seconds(30);  // a slow match must not look like a lost answer
  const auto got = client.call(rq, blocks, o);
  joins.join();
  EXPECT_EQ(got.reply.error(), "layers 3");
  EXPECT_EQ(recorded->matched(), 1) << "the recorder never matched the client: the test did not test it";
  EXPECT_EQ(handled.load(), 1);
  EXPECT_FALSE(events.any("re-issuing")) << events.lines();
}

// A participant that matched only one half of a server (here a request reader alone, as if its
// reply writer never matched) makes a waiting client replace its request writer and reply
// reader after rematch_after, and again each period; with the real server up, the replaced
// endpoints serve a call as before.
TEST_F(Distributed, AHalfMatchedServerMakesTheClientReplaceItsOtherHalf) {
  components::Participant client_side(in_process_options(domain_, "test-client"));
  MemoryClient client(client_side, "uniwm/test");
  const ClientEvents events(client);
  components::Participant half_side(in_process_options(domain_, "test-half"));
  components::Reader<uniwm::msg::MemoryRequestPubSubType> half(half_side, "rq/uniwm/testRequest", components::Channel::Control);
  EXPECT_FALSE(client.wait_for_server(std::chrono::milliseconds(2500), std::chrono::milliseconds(500)));
  EXPECT_EQ(half.matched(), 1) << "the half server never matched the client: the test did not test it";
  EXPECT_TRUE(events.any("replacing the request writer and the reply reader")) << events.lines();
  EXPECT_NE(client.describe_servers().find("reply writers in none"), std::string::npos) << client.describe_servers();
  EXPECT_NE(client.describe_servers().find("0 matched reply writer(s)"), std::string::npos) << client.describe_servers();

  components::Participant serving_side(in_process_options(domain_, "test-server"));
  MemoryServer server(serving_side, "uniwm/test", answer_with_layer_count);
  const Serving serving(server);
  ASSERT_TRUE(client.wait_for_server(std::chrono::seconds(20), std::chrono::milliseconds(500))) << client.describe_servers();
  auto [rq, blocks, o] = small_request(client);
  const auto got = client.call(rq, blocks, o);
  EXPECT_EQ(got.reply.error(), "layers 3");
}

// A request whose K/V blocks did not all arrive gets STATUS_INCOMPLETE, and that is not its
// answer: the same request re-issued with every block is served afresh, not from the cache.
TEST_F(Distributed, ARequestThatMissedSomeBlocksIsServedAfreshWhenReissuedWithAll) {
  components::Participant participant(in_process_options(domain_, "test"));
  MemoryServer server(participant, "uniwm/test", answer_with_layer_count, std::chrono::milliseconds(300));
  const Serving serving(server);
  MemoryClient client(participant, "uniwm/test");
  ASSERT_TRUE(client.wait_for_server(std::chrono::seconds(20)));
  auto [rq, blocks, o] = small_request(client);
  o.reissue_incomplete = false;  // to see the reply itself
  const auto partial = client.call(rq, {blocks[0], blocks[2]}, o);
  o.reissue_incomplete = true;
  EXPECT_EQ(partial.reply.status(), uniwm::msg::STATUS_INCOMPLETE) << partial.reply.error();
  EXPECT_NE(partial.reply.error().find("not all 3 arrived"), std::string::npos) << partial.reply.error();
  const auto whole = client.call(rq, blocks, o);
  EXPECT_EQ(whole.reply.status(), uniwm::msg::STATUS_OK) << whole.reply.error();
  EXPECT_EQ(whole.reply.error(), "layers 3");
}

// One participant floods a server with requests (some naming a billion blocks), reuses another
// client's request id for requests and for NaN K/V blocks: the other client's request, with its
// blocks, is still answered from its own blocks; the flood beyond the waiting limits is dropped
// unanswered and counted, the rest is answered with errors in its turn.
TEST_F(Distributed, AFloodFromOneParticipantIsDroppedOrRefusedWhileAnothersRequestIsServed) {
  components::Participant participant(in_process_options(domain_, "test"));
  MemoryServer server(participant, "uniwm/test", [](const uniwm::msg::MemoryRequest&, std::vector<worldmodel::LayerKv>&& kv) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    MemoryServer::Answer a;
    a.reply.error("layers " + std::to_string(kv.size()) + ", first value " + std::to_string(kv.empty() ? 0.f : kv[1].k(0, 0)));
    return a;
  });
  std::vector<std::string> errors;
  server.on_error = [&](const std::string& e) { errors.push_back(e); };  // the serving thread only
  std::atomic<bool> stop{false};
  std::thread serving([&] { server.run(stop); });
  components::Participant valid_participant(in_process_options(domain_, "valid"));
  MemoryClient client(valid_participant, "uniwm/test");
  ASSERT_TRUE(client.wait_for_server(std::chrono::seconds(20)));
  uniwm::msg::MemoryRequest rq;
  rq.request_id(client.next_request_id());
  rq.kv_blocks(3);

  std::atomic<bool> flooding{true};
  std::atomic<long> sent{0};
  std::thread rogue([&] {
    components::Participant p(in_process_options(domain_, "rogue"));
    components::Writer<uniwm::msg::MemoryRequestPubSubType> requests(p, "rq/uniwm/testRequest", components::Channel::Control);
    components::Writer<uniwm::msg::KvBlockPubSubType> kv(p, "rq/uniwm/testKv", components::Channel::Bulk);
    requests.wait_for_readers(1, std::chrono::seconds(10));
    auto nan_blocks = small_blocks(rq.request_id(), 3);
    for (auto& b : nan_blocks) std::fill_n(reinterpret_cast<float*>(b.payload().data()), 4, std::numeric_limits<float>::quiet_NaN());
    for (const auto& b : nan_blocks) kv.write(b);
    for (long i = 0; flooding; ++i) {
      uniwm::msg::MemoryRequest r;
      r.request_id(i % 3 == 0 ? rq.request_id() : (std::uint64_t{0xBAD} << 32) + i);
      r.kv_blocks(i % 2 ? 1000000000u : 0u);
      try {
        requests.write(r, nullptr, std::chrono::milliseconds(100));
        ++sent;
      } catch (const std::exception&) {  // a full history: keep flooding
      }
    }
  });
  const auto began = std::chrono::steady_clock::now();
  while (sent < 2000) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  components::CallOptions o;
  o.timeout = std::chrono::seconds(30);
  o.resend_after = std::chrono::seconds(2);
  const auto got = client.call(rq, small_blocks(rq.request_id(), 3), o);
  flooding = false;
  rogue.join();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - began).count();
  uniwm::msg::MemoryRequest too_many;
  too_many.request_id(client.next_request_id());
  too_many.kv_blocks(1000000000u);
  const auto refused = client.call(too_many, {}, o);
  stop = true;
  serving.join();
  EXPECT_EQ(refused.reply.status(), uniwm::msg::STATUS_BAD_REQUEST);
  EXPECT_NE(refused.reply.error().find("kv_blocks 1000000000 is more than a request may carry"), std::string::npos) << refused.reply.error();
  EXPECT_EQ(got.reply.status(), uniwm::msg::STATUS_OK) << got.reply.error();
  EXPECT_EQ(got.reply.error(), "layers 3, first value 0.500000");  // its own blocks, not the NaN ones
  const auto counts = server.counts();
  std::cout << "rogue requests sent " << sent << "; answered " << counts.served << " (" << counts.failed << " errors), dropped " << counts.dropped
            << "; lines logged " << errors.size() << "\n";
  EXPECT_GT(counts.dropped, 0u) << "the flood never passed the waiting limits: the test did not test them";
  EXPECT_GT(counts.failed, 0u);
  EXPECT_LE(counts.served + counts.dropped, static_cast<std::uint64_t>(sent) + 20);  // and the valid requests, re-issued or not
  // A few lines a second, however many failed.
  EXPECT_LE(errors.size(), static_cast<std::size_t>(server.limits().error_lines_per_second * (seconds + 3)));
}

// A logger killed and restarted into the same folder keeps what its predecessor recorded (a
// file of its own per start) and says so.
TEST_F(Distributed, ARestartedLoggerKeepsItsPredecessorsRecording) {
  const fs::path rec = work_->path() / "recording";
  NodeProcess& first = start("logger", {"--out", rec.string()}, "logger.log");
  first.kill_hard();
  ASSERT_TRUE(fs::exists(rec / "uniwm.mcap"));
  const auto size = fs::file_size(rec / "uniwm.mcap");
  EXPECT_GT(size, 0u);
  NodeProcess& second = start("logger", {"--out", rec.string()}, "logger2.log");
  EXPECT_NE(second.output().find("uniwm-1.mcap"), std::string::npos) << second.output();
  EXPECT_NE(second.output().find("kept"), std::string::npos) << second.output();
  second.stop();
  EXPECT_EQ(fs::file_size(rec / "uniwm.mcap"), size) << "the first recording was touched";
  EXPECT_EQ(recording::read_mcap(rec / "uniwm-1.mcap").channels.size(), recording::read_mcap(rec / "uniwm-1.mcap").channels.size());
  EXPECT_FALSE(recording::read_mcap(rec / "uniwm-1.mcap").channels.empty());
}

// Three participants each keep as many requests waiting as a client may (4 here), for blocks
// that never come: more than the server's room for all (8). A client with none waiting still
// gets in (the busiest one's newest request makes room) and is answered long before the others'
// waits run out.
TEST_F(Distributed, ManyFloodingParticipantsCannotLockAnotherClientOut) {
  components::Participant participant(in_process_options(domain_, "test"));
  components::ServerLimits limits;
  limits.waiting_per_client = 4;
  limits.waiting = 8;
  MemoryServer server(participant, "uniwm/test", answer_with_layer_count, std::chrono::seconds(60), limits);
  const Serving serving(server);
  std::vector<std::unique_ptr<components::Participant>> rogues;
  std::vector<std::unique_ptr<components::Writer<uniwm::msg::MemoryRequestPubSubType>>> writers;
  const std::size_t participants = 3;
  for (std::size_t r = 0; r < participants; ++r) {
    rogues.push_back(std::make_unique<components::Participant>(in_process_options(domain_, "rogue" + std::to_string(r))));
    writers.push_back(std::make_unique<components::Writer<uniwm::msg::MemoryRequestPubSubType>>(*rogues.back(), "rq/uniwm/testRequest",
                                                                                                components::Channel::Control));
  }
  for (auto& w : writers) ASSERT_TRUE(w->wait_for_readers(1, std::chrono::seconds(20)));
  for (std::size_t r = 0; r < participants; ++r)
    for (std::uint64_t i = 0; i < limits.waiting_per_client; ++i) {
      uniwm::msg::MemoryRequest rq;
      rq.request_id(((0xBAD0 + r) << 32) + i);
      rq.kv_blocks(1);  // never sent
      writers[r]->write(rq);
    }
  const std::uint64_t flood = participants * limits.waiting_per_client;
  ASSERT_GT(flood, limits.waiting);
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (server.counts().dropped < flood - limits.waiting && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_EQ(server.counts().dropped, flood - limits.waiting) << "the room for waiting requests is not full";

  components::Participant valid_participant(in_process_options(domain_, "valid"));
  MemoryClient client(valid_participant, "uniwm/test");
  ASSERT_TRUE(client.wait_for_server(std::chrono::seconds(20)));
  uniwm::msg::MemoryRequest rq;
  rq.request_id(client.next_request_id());
  rq.kv_blocks(3);
  components::CallOptions o;
  o.timeout = std::chrono::seconds(30);
  const auto t0 = std::chrono::steady_clock::now();
  const auto got = client.call(rq, small_blocks(rq.request_id(), 3), o);
  EXPECT_EQ(got.reply.status(), uniwm::msg::STATUS_OK) << got.reply.error();
  EXPECT_EQ(got.reply.error(), "layers 3");
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(30));  // the flood waits 60 s
  EXPECT_EQ(server.counts().dropped, flood - limits.waiting + 1);  // one of the busiest made room
}

// A server writes an answer only where a reply reader of its client's participant matched:
// requests from a participant that reads no replies (a flood, a raw replay) are served and
// counted, but their answers never reach, and never load, the clients that do read replies.
TEST_F(Distributed, AnswersGoOnlyToClientsThatReadReplies) {
  components::Participant participant(in_process_options(domain_, "test"));
  MemoryServer server(participant, "uniwm/test", answer_with_layer_count);
  const Serving serving(server);
  components::Participant rogue(in_process_options(domain_, "rogue"));
  components::Writer<uniwm::msg::MemoryRequestPubSubType> requests(rogue, "rq/uniwm/testRequest", components::Channel::Control);
  components::Participant watcher(in_process_options(domain_, "watcher"));
  std::atomic<int> heard{0};
  components::Reader<uniwm::msg::MemoryReplyPubSubType> replies(watcher, "rr/uniwm/testReply", components::Channel::Control,
                                                               [&](auto&&) { ++heard; });
  ASSERT_TRUE(requests.wait_for_readers(1, std::chrono::seconds(20)));
  ASSERT_TRUE(replies.wait_for_writers(1, std::chrono::seconds(20)));
  const std::uint64_t flood = 12;  // fewer than a client may keep waiting (16), so none is dropped
  for (std::uint64_t i = 0; i < flood; ++i) {
    uniwm::msg::MemoryRequest rq;
    rq.request_id((std::uint64_t{0xBAD} << 32) + i);
    requests.write(rq);
  }
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (server.counts().served < flood && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(server.counts().served, flood);
  EXPECT_EQ(server.counts().unreachable, flood);

  components::Participant valid(in_process_options(domain_, "valid"));
  MemoryClient client(valid, "uniwm/test");
  ASSERT_TRUE(client.wait_for_server(std::chrono::seconds(20)));
  SmallRequest r = small_request(client);
  const auto got = client.call(r.rq, r.blocks, r.options);
  EXPECT_EQ(got.reply.error(), "layers 3");
  // The valid client's answer may have been served before the server matched its reply reader,
  // and then delivered once it did (AnAnswerServedBeforeItsClientsReplyReaderMatched...).
  const auto counts = server.counts();
  EXPECT_LE(counts.delivered_late, 1u);
  EXPECT_EQ(counts.unreachable, flood + counts.delivered_late);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(heard.load(), 1) << "the watcher heard the rogue's answers, or not the valid client's";
}

// Discovery runs each way on its own, so a client can send before the server has matched its
// reply reader. The answer is then held and written once that reader matches, without the client
// re-issuing: here a participant sends a request and opens its reply reader only after the
// server has served it, and never sends again.
TEST_F(Distributed, AnAnswerServedBeforeItsClientsReplyReaderMatchedIsDeliveredOnceItMatches) {
  components::Participant participant(in_process_options(domain_, "test"));
  MemoryServer server(participant, "uniwm/test", answer_with_layer_count);
  const Serving serving(server);
  components::Participant late(in_process_options(domain_, "late"));
  components::Writer<uniwm::msg::MemoryRequestPubSubType> requests(late, "rq/uniwm/testRequest", components::Channel::Control);
  ASSERT_TRUE(requests.wait_for_readers(1, std::chrono::seconds(20)));
  uniwm::msg::MemoryRequest rq;
  rq.request_id((std::uint64_t{0x1A7E} << 32) + 1);
  requests.write(rq);
  auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (server.counts().served < 1 && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(server.counts().served, 1u);
  EXPECT_EQ(server.counts().unreachable, 1u) << "the request was answered before any reply reader existed";
  EXPECT_EQ(server.counts().delivered_late, 0u);

  std::atomic<int> heard{0};
  std::atomic<std::uint64_t> answered{0};
  components::Reader<uniwm::msg::MemoryReplyPubSubType> replies(late, "rr/uniwm/testReply", components::Channel::Control, [&](auto&& r) {
    answered = r.sample.request_id();
    ++heard;
  });
  until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (heard.load() < 1 && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(heard.load(), 1) << "the held answer never reached the reader that matched after it was served";
  EXPECT_EQ(answered.load(), rq.request_id());
  EXPECT_EQ(server.counts().delivered_late, 1u);
  EXPECT_EQ(server.counts().served, 1u) << "delivered from the cache, not served again";
}

// `uniwm replay FILE --summary`: messages per topic, the total, and the cut of a cut file.
std::map<std::string, std::size_t> recording_summary(const fs::path& file, std::string* cut = nullptr) {
  const auto r = run_command(std::string(UNIWM_CLI) + " replay " + file.string() + " --summary 2>&1");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  std::map<std::string, std::size_t> counts;
  std::istringstream lines(r.out);
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind("cut ", 0) == 0) {
      if (cut) *cut = line;
      continue;
    }
    const auto space = line.rfind(' ');
    if (space == std::string::npos || space + 1 == line.size()) continue;
    const std::string n = line.substr(space + 1);
    if (std::all_of(n.begin(), n.end(), [](char c) { return c >= '0' && c <= '9'; })) counts[line.substr(0, space)] = std::stoul(n);
  }
  return counts;
}

// A logger SIGKILLed mid-episode leaves a recording that reads up to the kill (flushed message
// by message), and one restarted into the same folder records on in a file of its own, with
// every trajectory record and episode event so far (transient local): what the killed one
// loses is what was published on the volatile topics while none ran. A logger that ran the
// whole time is the measure.
TEST_F(Distributed, ALoggerKilledMidEpisodeLeavesARecordingReadableUpToTheKillAndARestartedOneContinues) {
  const fs::path all = work_->path() / "whole", rec = work_->path() / "killed";
  NodeProcess& whole = start("logger", {"--out", all.string()}, "whole.log");
  NodeProcess& first = start("logger", {"--out", rec.string()}, "logger.log");
  const fs::path log = start_services().memory_log;
  NodeProcess& nav = navigate(work_->path() / "remote");
  ASSERT_TRUE(wait_for_appends(log, 3, std::chrono::seconds(60))) << nav.output();
  // The kill comes once this logger has recorded part of the episode: on a loaded machine it
  // can match the request topic only after the first appends (session 23 saw it record none).
  const auto recorded_a_request = [&] {
    return fs::exists(rec / "uniwm.mcap") && recording_summary(rec / "uniwm.mcap").count("rq/uniwm/backboneRequest") > 0;
  };
  const auto record_deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (!recorded_a_request() && std::chrono::steady_clock::now() < record_deadline && !nav.wait_exit(std::chrono::milliseconds(200))) {
  }
  ASSERT_TRUE(recorded_a_request()) << "the logger recorded no backbone request before the episodes ended\n" << nav.output() << who();
  first.kill_hard();
  NodeProcess& second = start("logger", {"--out", rec.string()}, "logger2.log");
  // A late joiner gets the records so far only from writers still alive: it must have matched
  // the planner before the episodes ended. On a loaded machine they may end first (it happened
  // 2 times in 45 runs beside two busy loops): then only the killed logger's part is checked.
  const fs::path restarted = rec / "uniwm-1.mcap";
  bool joined_in_time = false;
  while (!joined_in_time && !nav.wait_exit(std::chrono::milliseconds(100)))
    joined_in_time = fs::exists(restarted) && recording_summary(restarted)["messages"] > 0;
  ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(90))) << nav.output() << who();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  expect_same_as_reference(work_->path() / "remote");
  // The last samples reach the loggers. On a loaded machine the restarted one may take seconds
  // to receive the transient-local records, so wait until it holds what the whole one holds.
  const auto caught_up = [&] {
    if (!fs::exists(rec / "uniwm-1.mcap")) return false;
    auto got = recording_summary(rec / "uniwm-1.mcap"), want = recording_summary(all / "uniwm.mcap");
    for (const char* topic : {"uniwm/trajectory", "uniwm/episode"})
      if (!want.count(topic) || got[topic] < want[topic]) return false;
    return true;
  };
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  std::this_thread::sleep_for(std::chrono::seconds(1));
  while (joined_in_time && !caught_up() && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(std::chrono::milliseconds(250));
  second.stop();
  whole.stop();

  std::string cut, cut_second, cut_whole;
  const auto killed = recording_summary(rec / "uniwm.mcap", &cut);
  const auto after = recording_summary(rec / "uniwm-1.mcap", &cut_second);
  const auto measure = recording_summary(all / "uniwm.mcap", &cut_whole);
  EXPECT_NE(cut.find("truncated"), std::string::npos) << cut;  // no Footer: it was killed
  EXPECT_TRUE(cut_second.empty()) << cut_second;
  EXPECT_TRUE(cut_whole.empty()) << cut_whole;
  EXPECT_GT(killed.at("messages"), 0u);
  EXPECT_GT(killed.count("rq/uniwm/backboneRequest"), 0u) << "nothing of the episode was recorded before the kill";
  // The restarted logger has every trajectory record and episode event, as the whole one does.
  for (const char* topic : {"uniwm/trajectory", "uniwm/episode"}) {
    ASSERT_TRUE(measure.count(topic)) << topic;
    if (joined_in_time) {
      EXPECT_EQ(after.count(topic) ? after.at(topic) : 0u, measure.at(topic)) << topic;
    }
  }
  if (!joined_in_time) std::cout << "the episodes ended before the restarted logger had matched: its late join was not checked\n";
  // What the killed logger lost: the volatile samples published while no logger ran.
  const std::size_t lost = measure.at("messages") - std::min(measure.at("messages"), killed.at("messages") + after.at("messages"));
  std::cout << "whole recording " << measure.at("messages") << " messages; killed logger " << killed.at("messages")
            << ", restarted " << after.at("messages") << "; at least " << lost << " published while none ran\n";
}

// A logger that stops reading (frozen: alive to the OS, dead to DDS) must not hold the episode
// back: its K/V readers are best effort (Fast DDS 2.9 acknowledges a best-effort data-sharing
// reader's samples on delivery), so the episodes finish while it is frozen. Only the planner's
// exit waits, for its reliable control readers' lease (docs/RELIABILITY.md, session 17).
TEST_F(Distributed, AFrozenLoggerDoesNotHoldTheEpisodeBack) {
  NodeProcess& logger = start("logger", {"--out", (work_->path() / "rec").string()}, "logger.log");
  const fs::path log = start_services().memory_log;
  const fs::path out = work_->path() / "remote";
  NodeProcess& nav = navigate(out);
  ASSERT_TRUE(wait_for_appends(log, 2, std::chrono::seconds(60))) << nav.output();
  logger.freeze();
  const auto frozen_at = std::chrono::steady_clock::now();
  const bool done_while_frozen = nav.wait_exit(std::chrono::seconds(30));
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - frozen_at).count();
  logger.kill_hard();
  std::cout << "the planner exited " << seconds << " s after the logger froze\n";
  ASSERT_TRUE(done_while_frozen) << nav.output();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  EXPECT_EQ(nav.output().find("not sent"), std::string::npos) << nav.output();
  expect_same_as_reference(out);
}

// Decoding and memory settings other than the model folder's travel with the requests: the
// distributed run equals the in-process one with the same settings (and differs from the
// defaults, so the settings are not silently dropped). A store that fuses otherwise is refused,
// naming both values.
TEST_F(Distributed, NonDefaultDecodingAndMemorySettingsGiveTheInProcessResult) {
  const std::vector<std::string> decoding = {"--stop-threshold", "0.3", "--bin-choice", "median"};
  const std::vector<std::string> fusion = {"--memory-top-k", "1", "--memory-gamma", "0.5"};
  std::vector<std::string> settings = decoding;
  settings.insert(settings.end(), fusion.begin(), fusion.end());
  const fs::path reference = work_->path() / "reference-settings";
  std::string cmd = std::string(UNIWM_CLI) + " navigate " + common_args(reference) + " --threads 1";
  for (const auto& a : settings) cmd += " " + a;
  const auto ref = run_command(cmd + " 2>&1");
  ASSERT_EQ(ref.exit_code, 0) << ref.out;
  ASSERT_NE(episodes_of(reference), episodes_of(reference_)) << "these settings do not change the episodes; pick others";

  start("backbone", {"--threads", "1"}, "backbone.log");
  std::vector<std::string> memory_args = {"--log", (work_->path() / "memory.log").string()};
  memory_args.insert(memory_args.end(), fusion.begin(), fusion.end());
  NodeProcess& store = start("memory", memory_args, "memory.log.txt");
  EXPECT_NE(store.output().find("top_k 1, gamma 0.5"), std::string::npos) << store.output();
  start("tokenizer", {}, "tokenizer.log");
  NodeProcess& nav = navigate(work_->path() / "remote", settings);
  ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(90))) << nav.output();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  expect_same_as_reference(work_->path() / "remote", reference);

  NodeProcess& mismatch = navigate(work_->path() / "mismatch", decoding);  // the model's own memory settings
  ASSERT_TRUE(mismatch.wait_exit(std::chrono::seconds(60))) << mismatch.output();
  EXPECT_NE(mismatch.exit_code(), 0);
  for (const char* part : {"fuses with other settings", "top_k: 1 against 3"})
    EXPECT_NE(mismatch.output().find(part), std::string::npos) << mismatch.output();
}

TEST_F(Distributed, BadRequestsGetErrorRepliesAndTheNodesKeepServing) {
  start("backbone", {"--threads", "1"}, "backbone.log");
  const fs::path log = work_->path() / "memory.log";
  start("memory", {"--log", log.string()}, "memory.log.txt");
  components::ParticipantOptions po;
  po.domain = domain_;
  po.profiles_file = kProfiles;
  po.name = "bad-client";
  components::Participant p(po);
  const auto bundle = planner::ModelBundle::load(kModel);
  const auto& cfg = bundle.model->config();
  components::CallOptions call;
  call.timeout = std::chrono::seconds(30);
  components::RemoteMemoryStore store(p, cfg.num_key_value_heads, bundle.memory, nullptr, call);
  components::RemoteBackbone backbone(p, cfg.num_key_value_heads, nullptr, call);
  ASSERT_TRUE(store.client().wait_for_server(std::chrono::seconds(20)));
  ASSERT_TRUE(backbone.client().wait_for_server(std::chrono::seconds(20)));

  memory::IntraStepMemory entry;
  entry.layers.push_back({0, worldmodel::RowMatrix::Constant(4, cfg.kv_dim(), 0.5f), worldmodel::RowMatrix::Constant(4, cfg.kv_dim(), 0.25f)});
  expect_error_containing([&] { store.fuse(987654321, entry); }, {"unknown episode 987654321"});
  store.reset(7);
  store.append(7, entry);
  memory::IntraStepMemory nan = entry;
  nan.step = 1;
  nan.layers[0].v(2, 3) = std::numeric_limits<float>::quiet_NaN();
  expect_error_containing([&] { store.append(7, nan); }, {"NaN"});
  memory::IntraStepMemory narrow = entry;
  narrow.step = 1;
  narrow.layers[0].k = worldmodel::RowMatrix::Zero(4, cfg.kv_dim() / 2);
  narrow.layers[0].v = worldmodel::RowMatrix::Zero(4, cfg.kv_dim() / 2);
  expect_error_containing([&] { store.append(7, narrow); }, {"width"});
  // The same step twice (two planners deriving one episode id): refused before it is written.
  expect_error_containing([&] { store.append(7, entry); }, {"step 0 appended after step 0"});
  EXPECT_EQ(store.entries(7), 1u);  // nothing bad was stored, nothing good was lost

  const std::vector<int> bad_prompt = {1, 2, cfg.vocab_size + 5};
  expect_error_containing([&] { backbone.generate(bad_prompt, planner::Role::Action, {}, nullptr); }, {"outside the vocabulary", "position 2"});
  worldmodel::AttentionMemory wrong;
  wrong.layers.push_back({0, worldmodel::RowMatrix::Zero(3, cfg.kv_dim() + 8), worldmodel::RowMatrix::Zero(3, cfg.kv_dim() + 8)});
  const std::vector<int> prompt = {bundle.vocab.bos(), 10, 11, 12};
  expect_error_containing([&] { backbone.generate(prompt, planner::Role::Action, {}, &wrong); }, {"width"});
  const std::vector<int> layers = {cfg.num_hidden_layers + 3};
  expect_error_containing([&] { backbone.extract(prompt, {1, 2}, layers, false); }, {"layer"});
  // K/V named by reference that the server does not hold: MISSING_REFERENCE, nothing stored.
  auto status_of = [](const auto& response) { return response.reply.status(); };
  uniwm::msg::BackboneRequest by_ref;
  by_ref.request_id(backbone.client().next_request_id());
  by_ref.op(uniwm::msg::BACKBONE_GENERATE_ACTION);
  by_ref.prompt(std::vector<int32_t>(prompt.begin(), prompt.end()));
  // Decoding settings travel whole; a request without valid ones is refused, naming the field.
  const auto no_decoding = backbone.client().call(by_ref, {}, call);
  EXPECT_EQ(status_of(no_decoding), uniwm::msg::STATUS_BAD_REQUEST);
  EXPECT_NE(no_decoding.reply.error().find("decoding.stop_threshold"), std::string::npos) << no_decoding.reply.error();
  by_ref.request_id(backbone.client().next_request_id());
  by_ref.decoding(components::to_msg(worldmodel::DecodingSettings{}));
  by_ref.decoding().bin_choice(7);
  const auto bad_bins = backbone.client().call(by_ref, {}, call);
  EXPECT_NE(bad_bins.reply.error().find("decoding.bin_choice"), std::string::npos) << bad_bins.reply.error();
  by_ref.request_id(backbone.client().next_request_id());
  by_ref.decoding(components::to_msg(worldmodel::DecodingSettings{}));
  by_ref.memory_ref(123456789);
  EXPECT_EQ(status_of(backbone.client().call(by_ref, {}, call)), uniwm::msg::STATUS_MISSING_REFERENCE);
  uniwm::msg::BackboneRequest parts = by_ref;
  parts.request_id(backbone.client().next_request_id());
  parts.memory_ref(0);
  parts.memory_layers(1);
  uniwm::msg::MemoryPart part;
  part.origin(424242);
  parts.memory_parts().push_back(part);
  const auto missing = backbone.client().call(parts, {}, call);
  EXPECT_EQ(status_of(missing), uniwm::msg::STATUS_MISSING_REFERENCE);
  EXPECT_NE(missing.reply.error().find("extract 424242"), std::string::npos) << missing.reply.error();
  uniwm::msg::MemoryRequest append_ref;
  append_ref.request_id(store.client().next_request_id());
  append_ref.op(uniwm::msg::MEMORY_APPEND);
  append_ref.episode(7);
  append_ref.step(5);
  append_ref.by_reference(true);
  const auto no_fuse = store.client().call(append_ref, {}, call);
  EXPECT_EQ(status_of(no_fuse), uniwm::msg::STATUS_MISSING_REFERENCE);
  EXPECT_NE(no_fuse.reply.error().find("step 5"), std::string::npos) << no_fuse.reply.error();
  // Oversized: a prompt past the model's positions is an error reply; a K/V chunk past the
  // type's bound is refused by the writer before anything is sent.
  const std::vector<int> huge(static_cast<std::size_t>(cfg.max_position_embeddings) + 10, bundle.vocab.bos());
  expect_error_containing([&] { backbone.generate(huge, planner::Role::Action, {}, nullptr); }, {"max_position_embeddings"});
  {
    components::Writer<uniwm::msg::KvBlockPubSubType> raw(p, "rq/uniwm/backboneKv", components::Channel::Bulk);
    uniwm::msg::KvBlock big;
    big.payload().resize(uniwm::msg::KV_CHUNK_BYTES + 1);
    expect_error_containing([&] { raw.write(big); }, {"exceeds the bound", "rq/uniwm/backboneKv"});
  }
  // Still serving, and the stored entry is intact.
  const auto tokens = backbone.generate(prompt, planner::Role::Action, {}, nullptr);
  EXPECT_FALSE(tokens.empty());
  EXPECT_EQ(store.entries(7), 1u);
  memory::MemoryLog reread(log);
  EXPECT_EQ(reread.bank(7).size(), 1u);
}

// The peak resident memory of a process (VmHWM), in MB.
double peak_rss_mb(pid_t pid) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(status, line);)
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  return -1;
}

// A rogue participant floods every request topic and every K/V topic with hostile requests
// (unknown ops, episodes and references, tokens outside the vocabulary, NaN and oversized K/V,
// huge block counts, blocks that never come, duplicate request ids) while a valid client
// navigates: the valid episodes are still the in-process ones, every node is still up, and
// their memory stays bounded. Stopped, each server says how many requests it answered.
TEST_F(Distributed, ARogueClientFloodingEveryRequestTopicLeavesAValidClientServed) {
  NodeProcess& backbone = start("backbone", {"--threads", "1"}, "backbone.log");
  NodeProcess& store = start("memory", {"--log", (work_->path() / "memory.log").string()}, "memory.log.txt");
  NodeProcess& tokenizer = start("tokenizer", {}, "tokenizer.log");
  std::atomic<bool> stop{false};
  std::atomic<long> sent{0};
  std::thread rogue([&] {
    components::ParticipantOptions po;
    po.domain = domain_;
    po.profiles_file = kProfiles;
    po.name = "rogue";
    components::Participant p(po);
    components::Writer<uniwm::msg::BackboneRequestPubSubType> bb(p, "rq/uniwm/backboneRequest", components::Channel::Control);
    components::Writer<uniwm::msg::MemoryRequestPubSubType> mem(p, "rq/uniwm/memoryRequest", components::Channel::Control);
    components::Writer<uniwm::msg::TokenizerRequestPubSubType> tok(p, "rq/uniwm/tokenizerRequest", components::Channel::Control);
    components::Writer<uniwm::msg::KvBlockPubSubType> bb_kv(p, "rq/uniwm/backboneKv", components::Channel::Bulk);
    components::Writer<uniwm::msg::KvBlockPubSubType> mem_kv(p, "rq/uniwm/memoryKv", components::Channel::Bulk);
    // A full history fails the write after this long (not the default 10 s): the rogue keeps
    // flooding, and it stops soon after it is told to.
    constexpr auto kRoguePatience = std::chrono::milliseconds(20);
    std::mt19937_64 rng(11);
    const std::uint64_t tag = std::uint64_t{0xBAD} << 32;
    auto id = [&] { return rng() % 4 == 0 ? tag + 1 : tag + (rng() % 100000); };  // duplicates on purpose
    auto block = [&](std::uint64_t request) {
      uniwm::msg::KvBlock b;
      b.request_id(request);
      b.block_count(static_cast<std::uint32_t>(rng() % 3 == 0 ? 0xFFFFFFFFu : 1 + rng() % 4));
      b.block_index(static_cast<std::uint32_t>(rng() % 5));
      b.tokens(static_cast<std::int32_t>(rng() % 2 ? 0x7FFFFFFF : 1 + rng() % 8));
      b.heads(static_cast<std::int32_t>(rng() % 2 ? 1 << 20 : 2));
      b.head_dim(static_cast<std::int32_t>(rng() % 2 ? -5 : 16));
      b.chunks(static_cast<std::uint32_t>(1 + rng() % 2));
      b.total_bytes(rng() % 2 ? ~std::uint64_t{0} : 2ull * 4 * b.tokens() * b.heads() * b.head_dim());
      std::vector<float> values(64, std::numeric_limits<float>::quiet_NaN());
      b.payload().resize(values.size() * 4);
      std::memcpy(b.payload().data(), values.data(), b.payload().size());
      return b;
    };
    while (!stop) {
      try {
        uniwm::msg::BackboneRequest r;
        r.request_id(id());
        r.op(static_cast<std::uint8_t>(rng() % 6));
        r.prompt(std::vector<int32_t>(1 + rng() % 64, static_cast<int32_t>(rng() % 3 ? rng() : 5)));
        r.kv_blocks(static_cast<std::uint32_t>(rng() % 3 == 0 ? 1000000000u : rng() % 3));
        r.memory_ref(rng());
        r.layers(std::vector<int32_t>{static_cast<int32_t>(rng() % 1000) - 500});
        r.span_offset(static_cast<int32_t>(rng()));
        r.span_size(static_cast<int32_t>(rng()));
        bb.write(r, nullptr, kRoguePatience);
        if (r.kv_blocks() > 0 && r.kv_blocks() < 10) bb_kv.write(block(r.request_id()), nullptr, kRoguePatience);
        uniwm::msg::MemoryRequest m;
        m.request_id(id());
        m.op(static_cast<std::uint8_t>(rng() % 5));
        m.episode(rng());
        m.step(static_cast<int32_t>(rng() % 1000) - 10);
        m.kv_blocks(static_cast<std::uint32_t>(rng() % 4));
        m.by_reference(rng() % 2);
        mem.write(m, nullptr, kRoguePatience);
        if (m.kv_blocks() > 0) mem_kv.write(block(m.request_id()), nullptr, kRoguePatience);
        uniwm::msg::TokenizerRequest t;
        t.request_id(id());
        t.op(static_cast<std::uint8_t>(rng() % 6));
        t.image().width(static_cast<std::uint32_t>(rng() % 2 ? 100000 : 64));
        t.image().height(static_cast<std::uint32_t>(rng() % 2 ? 100000 : 64));
        t.image().encoding(rng() % 2 ? "rgb8" : "??");
        t.image().data().resize(rng() % 5000);
        t.ids(std::vector<int32_t>(rng() % 100, static_cast<int32_t>(rng())));
        t.text(std::string(rng() % 300, '\xff'));
        tok.write(t, nullptr, kRoguePatience);
        sent += 3;
      } catch (const std::exception&) {  // a full history: keep flooding
      }
    }
  });
  const fs::path out = work_->path() / "remote";
  using clock = std::chrono::steady_clock;
  auto seconds_since = [](clock::time_point t) { return std::chrono::duration<double>(clock::now() - t).count(); };
  const auto nav_start = clock::now();
  NodeProcess& nav = navigate(out);
  const bool done = nav.wait_exit(std::chrono::seconds(240));
  const double navigation = seconds_since(nav_start);
  {
    const std::time_t began = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now()) - static_cast<std::time_t>(navigation);
    char at[16];
    std::strftime(at, sizeof at, "%H:%M:%S", std::gmtime(&began));
    std::cout << "navigation from " << at << " UTC, " << navigation << " s\n";
    if (navigation > 15) std::cout << nav.output() << "\n";
  }
  const auto rogue_stop = clock::now();
  stop = true;
  rogue.join();
  std::cout << "rogue stopped in " << seconds_since(rogue_stop) << " s\n";
  ASSERT_TRUE(done) << nav.output();
  ASSERT_EQ(nav.exit_code(), 0) << nav.output();
  expect_same_as_reference(out);
  std::cout << "rogue requests sent " << sent << "\n";
  {  // how long discovery took under the flood
    std::istringstream lines(nav.output());
    for (std::string line; std::getline(lines, line);)
      if (line.find("found uniwm-") != std::string::npos) std::cout << line << "\n";
  }
  const std::vector<std::pair<const char*, NodeProcess*>> servers{{"backbone", &backbone}, {"memory", &store}, {"tokenizer", &tokenizer}};
  for (auto [name, node] : servers) {
    ASSERT_FALSE(node->wait_exit(std::chrono::milliseconds(10))) << "a node died:\n" << node->output();
    const double peak = peak_rss_mb(node->pid());
    EXPECT_LT(peak, 2048.0) << node->output();
    const auto node_stop = clock::now();
    node->stop();
    const double stopping = seconds_since(node_stop);
    const std::string out = node->output();
    const auto at = out.find("requests answered ");
    ASSERT_NE(at, std::string::npos) << out;
    std::cout << name << ": peak RSS " << peak << " MB; stopped in " << stopping << " s; "
              << out.substr(at, out.find('\n', at) - at) << "\n";
    // The rogue's requests were read and answered (with errors), not just left unread.
    EXPECT_EQ(out.find("requests answered 0 "), std::string::npos) << out;
  }
}

TEST_F(Distributed, GatewayRunsANavigationRequestFromAnOutsideClientLikeTheInProcessRollout) {
  start("backbone", {"--threads", "1"}, "backbone.log");
  start("memory", {"--log", (work_->path() / "memory.log").string()}, "memory.log.txt");
  start("tokenizer", {}, "tokenizer.log");
  const fs::path octomaps = work_->path() / "octomaps";
  start("gateway", {"--out", octomaps.string()}, "gateway.log");
  std::string dds;
  for (const auto& a : dds_args()) dds += " " + a;
  const std::string request = std::string(UNIWM_CLI) + " request --json --timeout 60" + dds;
  // No planner yet: the gateway says so.
  const auto none = run_command(request + " --data " + data_ + " --trajectory " + episodes_of(reference_)[0]["trajectory"].get<std::string>() +
                                " --max-steps 8 2>&1");
  EXPECT_NE(none.exit_code, 0);
  EXPECT_NE(none.out.find("no planner serves"), std::string::npos) << none.out;
  start("planner", {"--serve"}, "planner.log");

  for (const auto& want : episodes_of(reference_)) {
    const std::string traj = want["trajectory"].get<std::string>();
    const auto r = run_command(request + " --data " + data_ + " --trajectory " + traj + " --max-steps 8 --memory intra+cross 2>/dev/null");
    ASSERT_EQ(r.exit_code, 0) << r.out;
    const json got = json::parse(r.out);
    const auto& poses = want["predicted"];
    ASSERT_EQ(got["poses"].size(), poses.size()) << traj;
    for (std::size_t i = 0; i < poses.size(); ++i)
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(got["poses"][i][k].get<double>(), poses[i][k].get<double>(), 1e-9) << traj << " pose " << i;
    EXPECT_EQ(got["stopped"], want["stopped"]);
    EXPECT_EQ(got["actions"].size(), want["actions"].size());
    // The gateway recorded the episode's visited space.
    const fs::path bt = octomaps / (std::to_string(got["episode"].get<std::uint64_t>()) + ".bt");
    for (int i = 0; i < 100 && !fs::exists(bt); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    EXPECT_TRUE(fs::exists(bt)) << bt;
  }
  // Bad requests get an error naming the field; the system keeps serving.
  const auto bad = run_command(request + " --data " + data_ + " --trajectory " + episodes_of(reference_)[0]["trajectory"].get<std::string>() +
                               " --memory everything 2>&1");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.out.find("field 'memory'"), std::string::npos) << bad.out;
  const auto zero = run_command(request + " --data " + data_ + " --trajectory " + episodes_of(reference_)[0]["trajectory"].get<std::string>() +
                                " --max-steps 0 2>&1");
  EXPECT_NE(zero.exit_code, 0);
  EXPECT_NE(zero.out.find("max_steps"), std::string::npos) << zero.out;
  const auto again = run_command(request + " --data " + data_ + " --trajectory " + episodes_of(reference_)[0]["trajectory"].get<std::string>() +
                                 " --max-steps 2 2>/dev/null");
  EXPECT_EQ(again.exit_code, 0) << again.out;

  // A benchmark v2 task, chosen by --first-frame, is the one `uniwm navigate` runs.
  const fs::path v2 = work_->path() / "v2", v2_reference = work_->path() / "v2-reference";
  ASSERT_EQ(run_command(std::string(UNIWM_CLI) + " sim generate --benchmark v2 --style office --trajectories 1 --seed 5 --out " + v2.string() +
                        " 2>&1").exit_code, 0);
  const auto ref = run_command(std::string(UNIWM_CLI) + " navigate " + reference_args(v2.string(), v2_reference) + " --threads 1 2>&1");
  ASSERT_EQ(ref.exit_code, 0) << ref.out;
  const auto tasks = episodes_of(v2_reference);
  ASSERT_EQ(tasks.size(), 2u);
  const json& second = tasks[1];
  ASSERT_GT(second["first_frame"].get<int>(), 0);
  const std::string v2_task = " --data " + v2.string() + " --trajectory " + second["trajectory"].get<std::string>() + " --first-frame ";
  const auto r = run_command(request + v2_task + std::to_string(second["first_frame"].get<int>()) + " --max-steps 8 2>/dev/null");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const json got = json::parse(r.out);
  ASSERT_EQ(got["poses"].size(), second["predicted"].size());
  for (std::size_t i = 0; i < got["poses"].size(); ++i)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(got["poses"][i][k].get<double>(), second["predicted"][i][k].get<double>(), 1e-9) << "pose " << i;
  const auto no_task = run_command(request + v2_task + "3 2>&1");
  EXPECT_NE(no_task.exit_code, 0);
  EXPECT_NE(no_task.out.find("no task starting at frame 3 (its tasks start at 0, 10"), std::string::npos) << no_task.out;
}

}  // namespace
}  // namespace uniwm::test
