// How a client counts servers from matched-endpoint changes, without DDS traffic: a server is a
// participant with both a request reader and a reply writer; a recorder (reader only) is none;
// a change Fast DDS coalesced (0 or +-2, see MatchedPeers) is counted, not misattributed.
#include "components/common/server_presence.h"

#include <gtest/gtest.h>

namespace uniwm::components {
namespace {

ServerPresence::Prefix prefix_of_pid(unsigned pid) {
  ServerPresence::Prefix p;
  p.value[4] = static_cast<eprosima::fastrtps::rtps::octet>(pid & 0xff);
  p.value[5] = static_cast<eprosima::fastrtps::rtps::octet>(pid >> 8);
  return p;
}

TEST(ServerPresence, AServerNeedsBothHalvesInOneParticipant) {
  ServerPresence presence;
  const auto recorder = prefix_of_pid(4001), server = prefix_of_pid(4002);
  EXPECT_FALSE(presence.request_reader(recorder, true).appeared);
  EXPECT_EQ(presence.servers(), 0);
  EXPECT_FALSE(presence.request_reader(server, true).appeared);
  EXPECT_TRUE(presence.reply_writer(server, true).appeared);
  EXPECT_EQ(presence.servers(), 1);
  EXPECT_EQ(presence.describe(), "request readers in pid 4001, pid 4002; reply writers in pid 4002");
  EXPECT_TRUE(presence.wait_for_servers(1, std::chrono::milliseconds(0)));
  EXPECT_FALSE(presence.request_reader(recorder, false).all_gone);  // a recorder leaving changes nothing
  EXPECT_TRUE(presence.reply_writer(server, false).all_gone);
  EXPECT_EQ(presence.servers(), 0);
  EXPECT_EQ(presence.describe(), "request readers in pid 4002; reply writers in none");
  EXPECT_FALSE(presence.wait_for_servers(1, std::chrono::milliseconds(1)));
}

// One half can be forgotten (its local endpoint replaced), the other half kept.
TEST(ServerPresence, AForgottenHalfIsCountedAfreshAndTheOtherHalfStays) {
  ServerPresence presence;
  const auto server = prefix_of_pid(4100);
  EXPECT_FALSE(presence.any_request_reader());
  EXPECT_FALSE(presence.any_reply_writer());
  presence.request_reader(server, true);
  EXPECT_TRUE(presence.any_request_reader());
  EXPECT_FALSE(presence.any_reply_writer());
  presence.reply_writer(server, true);
  EXPECT_EQ(presence.servers(), 1);
  presence.forget_reply_writers();
  EXPECT_EQ(presence.servers(), 0);
  EXPECT_TRUE(presence.any_request_reader());
  EXPECT_EQ(presence.describe(), "request readers in pid 4100; reply writers in none");
  EXPECT_TRUE(presence.reply_writer(server, true).appeared) << "the replacement's match makes the server whole again";
  presence.forget_request_readers();
  EXPECT_FALSE(presence.any_request_reader());
  EXPECT_TRUE(presence.any_reply_writer());
}

TEST(MatchedPeers, ALateSubscriberHearsEveryPeerMatchedSoFar) {
  MatchedPeers peers;
  peers.update(prefix_of_pid(7), 1);
  peers.update(prefix_of_pid(7), 1);
  peers.update(prefix_of_pid(8), 1);
  peers.update(prefix_of_pid(8), -1);
  int heard = 0;
  peers.subscribe([&](const MatchedPeers::Prefix& p, bool matched) {
    EXPECT_EQ(pid_of(p), 7u);
    EXPECT_TRUE(matched);
    ++heard;
  });
  EXPECT_EQ(heard, 2);
  EXPECT_EQ(peers.describe(), "pid 7 x2");
}

TEST(MatchedPeers, ACoalescedChangeIsCountedAndNamedInTheDescription) {
  MatchedPeers peers;
  std::vector<bool> heard;
  peers.subscribe([&](const MatchedPeers::Prefix&, bool matched) { heard.push_back(matched); });
  peers.update(prefix_of_pid(9), 0);  // a +1 and a -1 reported as one callback
  EXPECT_TRUE(heard.empty());
  peers.update(prefix_of_pid(9), 2);  // two +1 reported as one
  ASSERT_EQ(heard.size(), 1u);
  EXPECT_TRUE(heard[0]);
  EXPECT_EQ(peers.describe(), "pid 9 (2 coalesced matched-status changes: counts may be off)");
}

}  // namespace
}  // namespace uniwm::components
