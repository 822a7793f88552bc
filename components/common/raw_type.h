#pragma once
// A type support that keeps samples as the serialized bytes they arrived as (CDR with its
// encapsulation header), under any registered type name: what a recorder stores and a replayer
// republishes without knowing the type.
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <string>
#include <vector>

namespace uniwm::components {

struct RawSample {
  std::vector<unsigned char> bytes;
};

class RawPubSubType : public eprosima::fastdds::dds::TopicDataType {
 public:
  using type = RawSample;
  explicit RawPubSubType(const std::string& type_name);
  bool serialize(void* data, eprosima::fastrtps::rtps::SerializedPayload_t* payload) override;
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* payload, void* data) override;
  std::function<uint32_t()> getSerializedSizeProvider(void* data) override;
  void* createData() override;
  void deleteData(void* data) override;
  bool getKey(void* data, eprosima::fastrtps::rtps::InstanceHandle_t* handle, bool force_md5) override;
};

}  // namespace uniwm::components
