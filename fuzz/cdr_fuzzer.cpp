// libFuzzer target for the CDR decoding of every IDL type (idl/Uniwm.idl, idl/Ros2Msgs.idl), as a
// node decodes what arrives on a topic: the first byte picks the type, the rest is the
// serialized payload (encapsulation header included). Any bytes must decode or be refused,
// never crash or read out of bounds (the type order is fuzz/idl_types.h's); what decodes must encode again and decode to the same bytes.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <vector>

#include "Ros2MsgsPubSubTypes.h"
#include "UniwmPubSubTypes.h"
#include "fuzz/idl_types.h"

namespace {

using eprosima::fastrtps::rtps::SerializedPayload_t;

struct Codec {
  virtual ~Codec() = default;
  virtual void round_trip(const std::uint8_t* data, std::size_t size) = 0;
};

template <class PubSub>
struct TypedCodec : Codec {
  void round_trip(const std::uint8_t* data, std::size_t size) override {
    PubSub type;
    SerializedPayload_t in(static_cast<std::uint32_t>(size));
    if (size > 0) std::memcpy(in.data, data, size);  // an empty payload has no buffer
    in.length = static_cast<std::uint32_t>(size);
    typename PubSub::type value;
    bool decoded = false;
    try {
      decoded = type.deserialize(&in, &value);
    } catch (...) {  // Fast CDR throws NotEnoughMemoryException on truncated input
      return;
    }
    if (!decoded) return;
    SerializedPayload_t out(type.getSerializedSizeProvider(&value)());
    if (!type.serialize(&value, &out)) __builtin_trap();
    typename PubSub::type again;
    if (!type.deserialize(&out, &again)) __builtin_trap();
    SerializedPayload_t out2(type.getSerializedSizeProvider(&again)());
    if (!type.serialize(&again, &out2)) __builtin_trap();
    if (out.length != out2.length || std::memcmp(out.data, out2.data, out.length) != 0) __builtin_trap();
  }
};

const std::vector<std::unique_ptr<Codec>>& codecs() {
  static const auto all = [] {
    std::vector<std::unique_ptr<Codec>> c;
    using namespace uniwm::msg;
    c.push_back(std::make_unique<TypedCodec<TokenSequencePubSubType>>());
    c.push_back(std::make_unique<TypedCodec<KvBlockPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<SamplingParamsPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<DecodingSettingsPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<MemoryPartPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<BackboneRequestPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<BackboneReplyPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<MemoryRequestPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<FusionPickPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<FusionSettingsPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<MemoryReplyPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<TokenizerRequestPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<TokenizerReplyPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<EpisodeControlPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<TrajectoryRecordPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<NavigationRequestPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<NavigationReplyPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<KeyValuePubSubType>>());
    c.push_back(std::make_unique<TypedCodec<DiagnosticPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<builtin_interfaces::msg::TimePubSubType>>());
    c.push_back(std::make_unique<TypedCodec<std_msgs::msg::HeaderPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<geometry_msgs::msg::PointPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<geometry_msgs::msg::QuaternionPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<geometry_msgs::msg::PosePubSubType>>());
    c.push_back(std::make_unique<TypedCodec<geometry_msgs::msg::PoseStampedPubSubType>>());
    c.push_back(std::make_unique<TypedCodec<sensor_msgs::msg::ImagePubSubType>>());
    if (c.size() != uniwm::fuzz::kIdlTypes.size()) __builtin_trap();  // the seeds' type bytes would be wrong
    return c;
  }();
  return all;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const auto& all = codecs();
  all[data[0] % all.size()]->round_trip(data + 1, size - 1);
  return 0;
}
