#include "components/common/participant.h"

#include <cstdlib>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastdds/rtps/transport/shared_mem/SharedMemTransportDescriptor.h>
#include <fastrtps/attributes/LibrarySettingsAttributes.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>

#include "components/common/raw_type.h"
#include "components/common/shm_ports.h"
#include "worldmodel/error.h"

namespace uniwm::components {

using namespace eprosima::fastdds::dds;
using eprosima::fastdds::rtps::SharedMemTransportDescriptor;
using eprosima::fastdds::rtps::UDPv4TransportDescriptor;

namespace {

constexpr const char* kProfile = "uniwm_participant";

Duration_t seconds(double s) {
  const auto whole = static_cast<int32_t>(s);
  return Duration_t(whole, static_cast<uint32_t>((s - whole) * 1e9));
}

DomainParticipantQos builtin_qos(const ParticipantOptions& o) {
  DomainParticipantQos q;
  auto shm = std::make_shared<SharedMemTransportDescriptor>();
  shm->max_message_size(kMaxSampleBytes);
  shm->segment_size(8 * kMaxSampleBytes);
  auto udp = std::make_shared<UDPv4TransportDescriptor>();
  udp->sendBufferSize = 4 * 1024 * 1024;
  udp->receiveBufferSize = 4 * 1024 * 1024;
  if (o.loopback_only) udp->interfaceWhiteList.emplace_back("127.0.0.1");
  q.transport().user_transports = {shm, udp};
  q.transport().use_builtin_transports = false;
  auto& d = q.wire_protocol().builtin.discovery_config;
  d.leaseDuration = seconds(o.lease_seconds);
  d.leaseDuration_announcementperiod = seconds(o.lease_seconds / 4);
  return q;
}

// Builtin traffic (discovery, writer liveliness) between participants of one process goes through
// the transports, not delivered in place. Fast DDS 2.9.1 delivers a participant's liveliness
// assertion in place while holding its own PDP mutex, and the receiving participant's listener
// takes that participant's PDP mutex: two participants asserting at once deadlock each other (an
// ABBA), and so does whatever then deletes one of their endpoints (eProsima/Fast-DDS#1950, #3115).
// Session 36 caught it in an in-process test, 1 hang in 60 runs. User data keeps in-place delivery.
// A profiles file loaded afterwards may set library_settings of its own.
void deliver_builtin_traffic_through_transports() {
  eprosima::fastrtps::LibrarySettingsAttributes settings;
  settings.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_USER_DATA_ONLY;
  eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(settings);
}

}  // namespace

Participant::Participant(const ParticipantOptions& o) : name_(o.name) {
  deliver_builtin_traffic_through_transports();
  auto* factory = DomainParticipantFactory::get_instance();
  DomainParticipantQos q;
  if (!o.profiles_file.empty() && factory->load_XML_profiles_file(o.profiles_file) != ReturnCode_t::RETCODE_OK)
    throw Error(o.profiles_file + ": Fast DDS could not load this XML profiles file");
  const bool have_profiles = !o.profiles_file.empty() || std::getenv("FASTRTPS_DEFAULT_PROFILES_FILE");
  if (have_profiles && factory->get_participant_qos_from_profile(kProfile, q) == ReturnCode_t::RETCODE_OK) {
    from_profiles_ = true;
  } else {
    if (!o.profiles_file.empty())
      throw Error(o.profiles_file + ": no participant profile named '" + std::string(kProfile) + "'");
    q = builtin_qos(o);
  }
  q.name(o.name);
  // Never the shared-memory ports of a killed predecessor (see shm_ports.h); a profile that
  // names an id keeps it.
  if (q.wire_protocol().participant_id < 0)
    if (const auto id = fresh_participant_id(o.domain)) q.wire_protocol().participant_id = *id;
  for (const auto& property : q.properties().properties())
    if (property.name() == "dds.sec.access.plugin") access_control_ = true;
  participant_ = factory->create_participant(o.domain, q);
  if (!participant_)
    throw Error("DDS: cannot create a participant on domain " + std::to_string(o.domain) +
                (access_control_ ? " (DDS Security is on: check the identity, governance and permissions files " + o.profiles_file + " names)" : ""));
  publisher_ = participant_->create_publisher(PUBLISHER_QOS_DEFAULT);
  subscriber_ = participant_->create_subscriber(SUBSCRIBER_QOS_DEFAULT);
  try {
    if (!publisher_ || !subscriber_) throw Error("DDS: cannot create a publisher or subscriber");
    load_endpoint_profiles(o);
  } catch (...) {
    participant_->delete_contained_entities();
    factory->delete_participant(participant_);
    participant_ = nullptr;
    throw;
  }
}

Participant::~Participant() {
  if (!participant_) return;
  participant_->delete_contained_entities();
  DomainParticipantFactory::get_instance()->delete_participant(participant_);
}

Topic* Participant::raw_topic(const std::string& name, const std::string& type_name, std::uint32_t max_bytes) {
  std::lock_guard lock(mutex_);
  if (auto it = topics_.find(name); it != topics_.end()) return it->second;
  TypeSupport type(new RawPubSubType(type_name, max_bytes));
  type.register_type(participant_);
  return topics_[name] = create_topic(name, type_name);
}

Topic* Participant::create_topic(const std::string& name, const std::string& type) {
  Topic* t = participant_->create_topic(name, type, TOPIC_QOS_DEFAULT);
  if (!t) throw Error("DDS: cannot create topic '" + name + "' of type " + type);
  return t;
}

std::string endpoint_profile(Channel c, bool writer, bool recorder) {
  const char* kind = c == Channel::Control ? "control" : c == Channel::Bulk ? "bulk" : c == Channel::State ? "state" : "record";
  if (recorder && !writer && c == Channel::Bulk) return "uniwm_bulk_recorder_reader";
  return std::string("uniwm_") + kind + (writer ? "_writer" : "_reader");
}

void Participant::load_endpoint_profiles(const ParticipantOptions& o) {
  // A profiles file that defines the endpoint profiles itself replaces qos.xml whole.
  DataWriterQos probe;
  if (from_profiles_ && publisher_->get_datawriter_qos_from_profile(endpoint_profile(Channel::Control, true), probe) == ReturnCode_t::RETCODE_OK) {
    qos_source_ = o.profiles_file.empty() ? std::string(std::getenv("FASTRTPS_DEFAULT_PROFILES_FILE")) : o.profiles_file;
    return;
  }
  const char* env = std::getenv("UNIWM_QOS_PROFILES");
  qos_source_ = !o.qos_profiles_file.empty() ? o.qos_profiles_file : env && *env ? env : UNIWM_DEFAULT_QOS_PROFILES;
  if (DomainParticipantFactory::get_instance()->load_XML_profiles_file(qos_source_) != ReturnCode_t::RETCODE_OK)
    throw Error(qos_source_ + ": Fast DDS could not load the endpoint QoS profiles (give them with --qos-profiles or UNIWM_QOS_PROFILES)");
}

std::string Participant::denied_hint() const {
  return access_control_ ? " (DDS Security is on: this participant's permissions may not allow the topic)" : "";
}

DataWriter* Participant::create_writer(Topic* topic, Channel c, DataWriterListener* listener) {
  DataWriterQos q;
  const std::string profile = endpoint_profile(c, true);
  if (publisher_->get_datawriter_qos_from_profile(profile, q) != ReturnCode_t::RETCODE_OK)
    throw Error(qos_source_ + ": no data_writer profile named '" + profile + "' (for topic '" + topic->get_name() + "')");
  DataWriter* w = publisher_->create_datawriter(topic, q, listener);
  if (!w) throw Error("DDS: cannot create a writer on '" + topic->get_name() + "' with profile " + profile + denied_hint());
  return w;
}

DataReader* Participant::create_reader(Topic* topic, Channel c, DataReaderListener* listener, bool recorder) {
  DataReaderQos q;
  const std::string profile = endpoint_profile(c, false, recorder);
  if (subscriber_->get_datareader_qos_from_profile(profile, q) != ReturnCode_t::RETCODE_OK)
    throw Error(qos_source_ + ": no data_reader profile named '" + profile + "' (for topic '" + topic->get_name() + "')");
  DataReader* r = subscriber_->create_datareader(topic, q, listener);
  if (!r) throw Error("DDS: cannot create a reader on '" + topic->get_name() + "' with profile " + profile + denied_hint());
  return r;
}

void Participant::delete_writer(DataWriter* w) {
  if (!w) return;
  // A process that ends right after its last write must not take unacknowledged samples with
  // it: give the readers a moment to acknowledge (a reader that died is dropped at its lease).
  w->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(2, 0));
  publisher_->delete_datawriter(w);
}

void Participant::delete_reader(DataReader* r) {
  if (r) subscriber_->delete_datareader(r);
}

}  // namespace uniwm::components
