#pragma once
// One DDS participant per process, with typed writers and readers. The participant's QoS
// (transports, discovery, lease) comes from a Fast DDS XML profiles file when one is given (or
// FASTRTPS_DEFAULT_PROFILES_FILE is set), otherwise from the built-in defaults below: a
// shared-memory transport sized for the largest KV sample plus UDPv4, built-in transports off,
// and a short participant lease so that a killed component is noticed within seconds.
// Every endpoint's QoS comes from XML profiles picked by name, uniwm_<channel>_writer and
// uniwm_<channel>_reader (deploy/fastdds/qos.xml, or the profiles file when it defines them).
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <map>
#include <memory>
#include <mutex>
#include <string>

namespace uniwm::components {

struct ParticipantOptions {
  int domain = 0;
  std::string name = "uniwm";
  std::string profiles_file;        // Fast DDS XML; empty: $FASTRTPS_DEFAULT_PROFILES_FILE or built-in
  double lease_seconds = 2.0;       // participant lease: how fast a dead peer is noticed
  bool loopback_only = false;       // UDP on 127.0.0.1 only (tests)
  std::string qos_profiles_file;    // endpoint profiles; empty: $UNIWM_QOS_PROFILES or deploy/fastdds/qos.xml
};

// How an endpoint's samples are kept and delivered.
enum class Channel {
  Control,  // reliable, volatile, keep all: requests, replies, records
  Bulk,     // reliable, volatile, preallocated history: KV blocks (over shared memory, not data-sharing)
  State,    // reliable, transient local, keep last 1: latest status for late joiners
  Record,   // reliable, transient local, keep last 1000: episode and trajectory records, so a
            // logger or gateway that joins late still gets the episode so far
};

class Participant {
 public:
  explicit Participant(const ParticipantOptions& options);
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  template <class PubSubType>
  eprosima::fastdds::dds::Topic* topic(const std::string& name) {
    std::lock_guard lock(mutex_);
    if (auto it = topics_.find(name); it != topics_.end()) return it->second;
    eprosima::fastdds::dds::TypeSupport type(new PubSubType());
    type.register_type(participant_);
    return topics_[name] = create_topic(name, type.get_type_name());
  }

  // A topic whose samples stay serialized bytes (recorders, replay), under the given type name.
  // max_bytes > 0: the type is bounded (see RawPubSubType).
  eprosima::fastdds::dds::Topic* raw_topic(const std::string& name, const std::string& type_name, std::uint32_t max_bytes = 0);

  eprosima::fastdds::dds::DataWriter* create_writer(eprosima::fastdds::dds::Topic* topic, Channel channel,
                                                    eprosima::fastdds::dds::DataWriterListener* listener);
  // recorder: the logger's reader (for bulk topics best effort, so it never holds writers back:
  // profile uniwm_bulk_recorder_reader).
  eprosima::fastdds::dds::DataReader* create_reader(eprosima::fastdds::dds::Topic* topic, Channel channel,
                                                    eprosima::fastdds::dds::DataReaderListener* listener, bool recorder = false);
  void delete_writer(eprosima::fastdds::dds::DataWriter* writer);
  void delete_reader(eprosima::fastdds::dds::DataReader* reader);

  eprosima::fastdds::dds::DomainParticipant* get() const { return participant_; }
  const std::string& name() const { return name_; }

 private:
  eprosima::fastdds::dds::Topic* create_topic(const std::string& name, const std::string& type);
  void load_endpoint_profiles(const ParticipantOptions& options);

  std::string name_;
  bool from_profiles_ = false;
  bool access_control_ = false;  // DDS Security's access control is on: a refused endpoint may be denied
  std::string denied_hint() const;
  std::string qos_source_;  // the file the endpoint profiles came from (for errors)
  eprosima::fastdds::dds::DomainParticipant* participant_ = nullptr;
  eprosima::fastdds::dds::Publisher* publisher_ = nullptr;
  eprosima::fastdds::dds::Subscriber* subscriber_ = nullptr;
  std::mutex mutex_;
  std::map<std::string, eprosima::fastdds::dds::Topic*> topics_;
};

// The profile names of a channel's endpoints: "uniwm_bulk_writer", "uniwm_record_reader", ...
std::string endpoint_profile(Channel channel, bool writer, bool recorder = false);

// Largest serialized sample the built-in transport must carry (a full KV chunk plus header).
constexpr std::uint32_t kMaxSampleBytes = 4u * 1024 * 1024 + 64 * 1024;

}  // namespace uniwm::components
