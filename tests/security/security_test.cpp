// DDS Security for the nodes (deploy/security/make_security.sh): PKI-DH authentication, AES-GCM
// encryption and access control on every topic, on loopback. A secure run gives the plain run's
// episodes; a participant without a valid identity (none, or one from another CA) discovers
// nothing and records no sample; an identity without permission for a topic cannot publish on it.
#include <gtest/gtest.h>

#include <chrono>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>

#include "../components/episodes.h"
#include "../components/node_process.h"
#include "../components/reference_run.h"
#include "../test_util.h"
#include "recording/mcap.h"

namespace uniwm::test {
namespace {

namespace fs = std::filesystem;

const std::string kPlain = std::string(UNIWM_SOURCE_DIR) + "/deploy/fastdds/loopback.xml";
const std::string kMake = std::string(UNIWM_SOURCE_DIR) + "/deploy/security/make_security.sh";

class Security : public NodeSuite {
 protected:
  static void SetUpTestSuite() {
    NodeSuite::SetUpTestSuite();
    if (HasFatalFailure()) return;
    secure_ = dir_->path() / "security";
    auto r = run_command(kMake + " " + secure_.string() + " --base " + kPlain + " 2>&1");
    ASSERT_EQ(r.exit_code, 0) << r.out;
    // Identities from a CA of their own, which the nodes' CA never signed.
    rogue_ = dir_->path() / "rogue";
    r = run_command(kMake + " " + rogue_.string() + " --base " + kPlain + " 2>&1");
    ASSERT_EQ(r.exit_code, 0) << r.out;
  }

  static std::string common_args(const fs::path& out) { return reference_args(data_, out); }
  // A principal's profiles file ("" for the plain one).
  static std::string profiles(const std::string& principal, const fs::path& from = secure_) {
    return principal.empty() ? kPlain : (from / principal / "profiles.xml").string();
  }
  NodeProcess& spawn(std::vector<std::string> argv, const std::string& profile, const std::string& log) {
    for (const std::string& a : {std::string("--domain"), std::to_string(domain_), std::string("--profiles"), profile}) argv.push_back(a);
    nodes_.push_back(std::make_unique<NodeProcess>(argv, work_->path() / log));
    EXPECT_TRUE(nodes_.back()->started());
    return *nodes_.back();
  }
  NodeProcess& start(const std::string& node, const std::string& profile, std::vector<std::string> extra = {}) {
    std::vector<std::string> argv = {kNodes + "/uniwm-" + node};
    if (node != "logger" && node != "gateway") argv.insert(argv.end(), {"--model", kModel});
    for (auto& a : extra) argv.push_back(a);
    NodeProcess& p = spawn(argv, profile, node + std::to_string(nodes_.size()) + ".log");
    // Up to two rejoins of a server waiting for its recorder (server_start.h).
    EXPECT_TRUE(p.wait_for_output("serving", std::chrono::seconds(45))) << p.output();
    return p;
  }
  // Each serves once the secure logger has matched its answers (rejoining the domain until then),
  // so that the recording holds them.
  void start_services(const std::string& backbone, const std::string& memory, const std::string& tokenizer) {
    const std::vector<std::string> recorded = {"--wait-recorders", "1", "--discovery-timeout", "40"};
    auto with = [&](std::vector<std::string> args) {
      args.insert(args.end(), recorded.begin(), recorded.end());
      return args;
    };
    start("backbone", backbone, with({"--threads", "1"}));
    start("memory", memory, with({"--log", (work_->path() / "memory.log").string()}));
    start("tokenizer", tokenizer, with({}));
  }
  NodeProcess& navigate(const fs::path& out, const std::string& profile, const std::vector<std::string>& extra = {}) {
    std::vector<std::string> argv = {UNIWM_CLI, "navigate", "--remote", "--resend-after", "3"};
    for (auto& a : extra) argv.push_back(a);
    std::istringstream words(common_args(out));
    for (std::string w; words >> w;) argv.push_back(w);
    return spawn(argv, profile, out.filename().string() + ".log");
  }
  double navigate_and_compare(const fs::path& out, const std::string& profile, const std::vector<std::string>& extra = {}) {
    const auto t0 = std::chrono::steady_clock::now();
    NodeProcess& nav = navigate(out, profile, extra);
    EXPECT_TRUE(nav.wait_exit(std::chrono::seconds(200))) << nav.output();
    EXPECT_EQ(nav.exit_code(), 0) << nav.output();
    const auto got = episodes_of(out), want = episodes_of(reference_);
    EXPECT_EQ(got.size(), want.size());
    for (std::size_t i = 0; i < got.size() && i < want.size(); ++i) EXPECT_EQ(got[i], want[i]) << "episode " << i;
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  static std::map<std::string, int> recorded_per_topic(NodeProcess& logger, const fs::path& dir) {
    logger.stop();
    const auto mcap = recording::read_mcap(dir / "uniwm.mcap");
    std::map<std::string, int> n;
    for (const auto& m : mcap.messages) ++n[mcap.channels.at(m.channel_id).topic];
    return n;
  }

  inline static fs::path secure_, rogue_;
};

TEST_F(Security, ASecureRunGivesThePlainEpisodesAndOutsidersWithoutAValidIdentityHearNothing) {
  const fs::path secure_rec = work_->path() / "secure_rec", plain_rec = work_->path() / "plain_rec", rogue_rec = work_->path() / "rogue_rec";
  NodeProcess& logger = start("logger", profiles("logger"), {"--out", secure_rec.string()});
  NodeProcess& plain_logger = start("logger", profiles(""), {"--out", plain_rec.string()});
  NodeProcess& rogue_logger = start("logger", profiles("logger", rogue_), {"--out", rogue_rec.string()});
  start_services(profiles("backbone"), profiles("memory"), profiles("tokenizer"));
  const double seconds = navigate_and_compare(work_->path() / "secure", profiles("planner"), {"--wait-recorders", "1", "--discovery-timeout", "30"});
  std::cout << "secure episodes: " << seconds << " s\n";

  // The logger with the nodes' CA heard the episodes; the plain one and the rogue-CA one nothing.
  const auto heard = recorded_per_topic(logger, secure_rec);
  EXPECT_GT(heard.count("uniwm/trajectory") ? heard.at("uniwm/trajectory") : 0, 0);
  EXPECT_GT(heard.count("rr/uniwm/backboneKv") ? heard.at("rr/uniwm/backboneKv") : 0, 0);
  for (auto* outsider : {&plain_logger, &rogue_logger}) {
    const auto got = recorded_per_topic(*outsider, outsider == &plain_logger ? plain_rec : rogue_rec);
    int samples = 0;
    for (const auto& [topic, n] : got) samples += n;
    EXPECT_EQ(samples, 0) << (outsider == &plain_logger ? "a participant without security" : "an identity from another CA") << " recorded samples";
  }

  // Neither finds the services: the requests of a plain or rogue planner are never answered.
  for (const std::string& outsider : {profiles(""), profiles("planner", rogue_)}) {
    NodeProcess& nav = navigate(work_->path() / "outsider", outsider, {"--discovery-timeout", "5"});
    ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(60))) << nav.output();
    EXPECT_NE(nav.exit_code(), 0) << outsider << "\n" << nav.output();
    EXPECT_NE(nav.output().find("no uniwm-backbone answered"), std::string::npos) << nav.output();
  }
}

TEST_F(Security, AnIdentityWithoutPermissionForATopicCannotPublishOnIt) {
  // The tokenizer's identity can neither serve the memory topics nor send memory requests.
  NodeProcess& fake_store = spawn({kNodes + "/uniwm-memory", "--model", kModel, "--log", (work_->path() / "m.log").string()},
                                  profiles("tokenizer"), "fake_store.log");
  ASSERT_TRUE(fake_store.wait_exit(std::chrono::seconds(30))) << fake_store.output();
  EXPECT_NE(fake_store.exit_code(), 0);
  EXPECT_NE(fake_store.output().find("cannot create a reader on 'rq/uniwm/memoryKv'"), std::string::npos) << fake_store.output();
  EXPECT_NE(fake_store.output().find("permissions"), std::string::npos) << fake_store.output();
  NodeProcess& fake_planner = navigate(work_->path() / "fake_planner", profiles("tokenizer"), {"--discovery-timeout", "5"});
  ASSERT_TRUE(fake_planner.wait_exit(std::chrono::seconds(30))) << fake_planner.output();
  EXPECT_NE(fake_planner.exit_code(), 0);
  EXPECT_NE(fake_planner.output().find("cannot create a writer on 'rq/uniwm/"), std::string::npos) << fake_planner.output();
  // A client may call the gateway only, not the backbone.
  NodeProcess& nav = navigate(work_->path() / "client", profiles("client"), {"--discovery-timeout", "5"});
  ASSERT_TRUE(nav.wait_exit(std::chrono::seconds(30))) << nav.output();
  EXPECT_NE(nav.exit_code(), 0);
  EXPECT_NE(nav.output().find("cannot create a writer on 'rq/uniwm/"), std::string::npos) << nav.output();
  // A valid identity allowed to join but to read diagnostics only cannot record the episodes.
  NodeProcess& intruder = spawn({kNodes + "/uniwm-logger", "--out", (work_->path() / "intruder").string()}, profiles("intruder"), "intruder.log");
  ASSERT_TRUE(intruder.wait_exit(std::chrono::seconds(30))) << intruder.output();
  EXPECT_NE(intruder.exit_code(), 0);
  EXPECT_NE(intruder.output().find("cannot create a reader on"), std::string::npos) << intruder.output();
}

TEST_F(Security, TheSecurityMakerRefusesABaseWithoutTheNodesParticipantProfile) {
  const fs::path bad = work_->path() / "bad.xml";
  write_bytes(bad, "<dds><profiles><participant profile_name=\"other\"><rtps/></participant></profiles></dds>");
  const auto r = run_command(kMake + " " + (work_->path() / "s").string() + " --base " + bad.string() + " 2>&1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.out.find("no participant profile uniwm_participant"), std::string::npos) << r.out;
  const auto range = run_command(kMake + " " + (work_->path() / "s").string() + " --domains 7 2>&1");
  EXPECT_NE(range.exit_code, 0);
  EXPECT_NE(range.out.find("--domains must be MIN-MAX"), std::string::npos) << range.out;
}

}  // namespace
}  // namespace uniwm::test
