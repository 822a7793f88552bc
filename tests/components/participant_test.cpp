// The participant without node processes: endpoint QoS comes from XML profiles picked by name
// (deploy/fastdds/qos.xml, or a deployment's own file without a rebuild), a missing profile is
// an error naming it, and participant ids never take a dead process's shared-memory ports.
// CTest runs every test in a process of its own, so each one loads its profile files afresh.
#include "components/common/participant.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <fstream>

#include "../test_util.h"
#include "UniwmPubSubTypes.h"
#include "components/common/shm_ports.h"

namespace uniwm::components {
namespace {

using namespace eprosima::fastdds::dds;
namespace fs = std::filesystem;

const std::string kLoopback = std::string(UNIWM_SOURCE_DIR) + "/deploy/fastdds/loopback.xml";

ParticipantOptions options(const std::string& profiles) {
  ParticipantOptions o;
  o.domain = 200 + static_cast<int>(::getpid() % 30);
  o.profiles_file = profiles;
  o.name = "participant-test";
  return o;
}

// A profiles file with the loopback participant and the endpoint profiles given here.
std::string profiles_with(const test::TempDir& dir, const std::string& endpoints) {
  std::string participant = test::read_bytes(kLoopback);
  participant.replace(participant.find("</profiles>"), 11, endpoints + "</profiles>");
  const fs::path p = dir / "profiles.xml";
  test::write_bytes(p, participant);
  return p.string();
}

TEST(Participant, EndpointQosComesFromTheNamedProfilesOfQosXml) {
  Participant p(options(kLoopback));
  Topic* kv = p.topic<uniwm::msg::KvBlockPubSubType>("rq/uniwm/testKv");
  DataWriter* w = p.create_writer(kv, Channel::Bulk, nullptr);
  const DataWriterQos wq = w->get_qos();
  // Off: a SIGKILLed data-sharing reader can hang or abort its writer in Fast DDS 2.9.1.
  EXPECT_EQ(wq.data_sharing().kind(), OFF);
  EXPECT_EQ(wq.endpoint().history_memory_policy, eprosima::fastrtps::rtps::PREALLOCATED_WITH_REALLOC_MEMORY_MODE);
  EXPECT_EQ(wq.resource_limits().max_samples, 32);
  EXPECT_EQ(wq.reliable_writer_qos().times.heartbeatPeriod, Duration_t(0, 50000000));
  EXPECT_EQ(wq.liveliness().kind, AUTOMATIC_LIVELINESS_QOS);
  EXPECT_EQ(wq.liveliness().lease_duration, Duration_t(1, 0));
  EXPECT_EQ(wq.reliability().kind, RELIABLE_RELIABILITY_QOS);
  EXPECT_EQ(wq.durability().kind, VOLATILE_DURABILITY_QOS);
  DataReader* recorder = p.create_reader(kv, Channel::Bulk, nullptr, true);
  EXPECT_EQ(recorder->get_qos().reliability().kind, BEST_EFFORT_RELIABILITY_QOS);
  EXPECT_EQ(p.create_reader(kv, Channel::Bulk, nullptr)->get_qos().resource_limits().max_samples, 64);
  Topic* records = p.topic<uniwm::msg::TrajectoryRecordPubSubType>("uniwm/testTrajectory");
  const DataReaderQos rq = p.create_reader(records, Channel::Record, nullptr)->get_qos();
  EXPECT_EQ(rq.durability().kind, TRANSIENT_LOCAL_DURABILITY_QOS);
  EXPECT_EQ(rq.history().kind, KEEP_LAST_HISTORY_QOS);
  EXPECT_EQ(rq.history().depth, 1000);
  Topic* state = p.topic<uniwm::msg::EpisodeControlPubSubType>("uniwm/testState");
  EXPECT_EQ(p.create_writer(state, Channel::State, nullptr)->get_qos().history().depth, 1);
}

// A deployment changes QoS in its own profiles file: no rebuild.
TEST(Participant, AProfilesFileThatDefinesTheEndpointProfilesReplacesQosXml) {
  test::TempDir dir;
  std::string endpoints = test::read_bytes(std::string(UNIWM_SOURCE_DIR) + "/deploy/fastdds/qos.xml");
  endpoints = endpoints.substr(endpoints.find("<profiles>") + 10);
  endpoints = endpoints.substr(0, endpoints.find("</profiles>"));
  const std::string from = "<depth>1000</depth>";
  for (auto at = endpoints.find(from); at != std::string::npos; at = endpoints.find(from)) endpoints.replace(at, from.size(), "<depth>7</depth>");
  Participant p(options(profiles_with(dir, endpoints)));
  Topic* records = p.topic<uniwm::msg::TrajectoryRecordPubSubType>("uniwm/testTrajectory");
  EXPECT_EQ(p.create_writer(records, Channel::Record, nullptr)->get_qos().history().depth, 7);
}

TEST(Participant, AMissingEndpointProfileIsAnErrorNamingItAndTheFile) {
  test::TempDir dir;
  const std::string only_control = R"(<data_writer profile_name="uniwm_control_writer"><qos><reliability><kind>RELIABLE</kind></reliability></qos></data_writer>)";
  const std::string file = profiles_with(dir, only_control);
  Participant p(options(file));
  Topic* kv = p.topic<uniwm::msg::KvBlockPubSubType>("rq/uniwm/testKv");
  test::expect_error_containing([&] { p.create_writer(kv, Channel::Bulk, nullptr); }, {"uniwm_bulk_writer", "profiles.xml", "rq/uniwm/testKv"});
}

TEST(Participant, EndpointProfilesThatCannotBeLoadedAreAnErrorNamingTheFile) {
  test::TempDir dir;
  ParticipantOptions bad = options(kLoopback);
  bad.qos_profiles_file = (dir / "absent.xml").string();
  test::expect_error_containing([&] { Participant q(bad); }, {"absent.xml", "endpoint QoS profiles"});
}

// The rule behind restarted nodes' ports (Fast DDS 2.9 hands a restarted node its dead
// predecessor's shared-memory ports otherwise): a port with any file left is taken; ids rotate.
TEST(ShmPorts, AnIdWhosePortsHaveFilesIsSkippedAndIdsRotate) {
  test::TempDir dir;
  ShmPortRules rules;
  rules.directory = dir.path();
  rules.max_ids = 4;
  EXPECT_EQ(participant_ports(3, 2), std::make_pair(7400 + 750 + 10 + 4, 7400 + 750 + 11 + 4));
  EXPECT_EQ(fresh_participant_id(3, rules), 0);
  EXPECT_EQ(fresh_participant_id(3, rules), 1);  // after the last one handed out, even though 0 is free again
  test::write_bytes(dir / ("fastrtps_port" + std::to_string(participant_ports(3, 2).second)), "");
  test::write_bytes(dir / ("fastrtps_port" + std::to_string(participant_ports(3, 3).first) + "_el"), "");
  EXPECT_TRUE(ports_in_use(3, 2, rules));
  EXPECT_EQ(fresh_participant_id(3, rules), 0) << "ids 2 and 3 have leftover port files; the search wraps";
  EXPECT_EQ(fresh_participant_id(3, rules), 1);
  test::write_bytes(dir / ("fastrtps_port" + std::to_string(participant_ports(3, 0).first)), "");
  test::write_bytes(dir / ("fastrtps_port" + std::to_string(participant_ports(3, 1).first)), "");
  EXPECT_EQ(fresh_participant_id(3, rules), std::nullopt) << "every id taken: Fast DDS chooses";
  rules.max_ids = 1000;
  EXPECT_LE(participant_ports(232, fresh_participant_id(232, rules).value()).second, 65535) << "ids stay inside the port range";
}

}  // namespace
}  // namespace uniwm::components
