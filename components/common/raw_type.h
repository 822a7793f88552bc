#pragma once
// A type support that keeps samples as the serialized bytes they arrived as (CDR with its
// encapsulation header), under any registered type name: what a recorder stores and a replayer
// republishes without knowing the type.
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <cstdint>
#include <string>
#include <vector>

namespace uniwm::components {

struct RawSample {
  std::vector<unsigned char> bytes;
};

class RawPubSubType : public eprosima::fastdds::dds::TopicDataType {
 public:
  using type = RawSample;
  // max_bytes > 0 declares the type bounded (at most that many serialized bytes), so a reader
  // of a bounded topic gets data-sharing delivery like the typed readers do.
  explicit RawPubSubType(const std::string& type_name, std::uint32_t max_bytes = 0);
  bool is_bounded() const override { return bounded_; }
  bool serialize(void* data, eprosima::fastrtps::rtps::SerializedPayload_t* payload) override;
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* payload, void* data) override;
  std::function<uint32_t()> getSerializedSizeProvider(void* data) override;
  void* createData() override;
  void deleteData(void* data) override;
  bool getKey(void* data, eprosima::fastrtps::rtps::InstanceHandle_t* handle, bool force_md5) override;

 private:
  bool bounded_ = false;
};

}  // namespace uniwm::components
