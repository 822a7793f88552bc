#include "components/common/raw_type.h"

#include <cstring>
#include <fastdds/rtps/common/SerializedPayload.h>

namespace uniwm::components {

RawPubSubType::RawPubSubType(const std::string& type_name, std::uint32_t max_bytes) : bounded_(max_bytes > 0) {
  setName(type_name.c_str());
  m_typeSize = bounded_ ? max_bytes : 64 * 1024;  // unbounded: a starting size; larger samples reallocate
  m_isGetKeyDefined = false;
}

bool RawPubSubType::serialize(void* data, eprosima::fastrtps::rtps::SerializedPayload_t* payload) {
  const auto& b = static_cast<RawSample*>(data)->bytes;
  if (b.size() < 4 || b.size() > payload->max_size) return false;
  std::memcpy(payload->data, b.data(), b.size());
  payload->length = static_cast<uint32_t>(b.size());
  payload->encapsulation = b[1] == 1 ? CDR_LE : CDR_BE;
  return true;
}

bool RawPubSubType::deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* payload, void* data) {
  auto& b = static_cast<RawSample*>(data)->bytes;
  b.assign(payload->data, payload->data + payload->length);
  return true;
}

std::function<uint32_t()> RawPubSubType::getSerializedSizeProvider(void* data) {
  return [data] { return static_cast<uint32_t>(static_cast<RawSample*>(data)->bytes.size()); };
}

void* RawPubSubType::createData() { return new RawSample(); }
void RawPubSubType::deleteData(void* data) { delete static_cast<RawSample*>(data); }
bool RawPubSubType::getKey(void*, eprosima::fastrtps::rtps::InstanceHandle_t*, bool) { return false; }

}  // namespace uniwm::components
