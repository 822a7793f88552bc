// The IDL pipeline: fastddsgen-generated types serialize and deserialize exactly through their
// Fast DDS type support, the ROS 2 types carry ROS 2's type names, and damaged payloads fail.
#include <gtest/gtest.h>

#include <fastdds/rtps/common/SerializedPayload.h>

#include "Ros2MsgsPubSubTypes.h"
#include "UniwmPubSubTypes.h"

namespace {

template <class Type, class T>
T round_trip(const T& in) {
  Type type;
  T copy = in;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(type.getSerializedSizeProvider(&copy)());
  EXPECT_TRUE(type.serialize(&copy, &payload));
  T out;
  EXPECT_TRUE(type.deserialize(&payload, &out));
  return out;
}

TEST(Idl, TokenSequenceRoundTrips) {
  uniwm::msg::TokenSequence s;
  s.header().stamp().sec(1700000000);
  s.header().stamp().nanosec(123456789u);
  s.header().frame_id("tokenizer");
  s.episode(42);
  s.step(7);
  s.ids({0, 17, 5, 1023, -1, 2147483647});
  EXPECT_EQ(round_trip<uniwm::msg::TokenSequencePubSubType>(s), s);
}

TEST(Idl, KvBlockRoundTripsItsPayloadExactly) {
  uniwm::msg::KvBlock b;
  b.request_id(99);
  b.episode(3);
  b.step(4);
  b.layer(15);
  b.tokens(2);
  b.heads(1);
  b.head_dim(2);
  b.chunks(1);
  b.total_bytes(32);
  std::vector<uint8_t> bytes(32);
  for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<uint8_t>(i * 37);
  b.payload(bytes);
  const auto out = round_trip<uniwm::msg::KvBlockPubSubType>(b);
  EXPECT_EQ(out, b);
  EXPECT_EQ(out.payload(), bytes);
}

TEST(Idl, Ros2TypesCarryRos2TypeNames) {
  EXPECT_STREQ(sensor_msgs::msg::ImagePubSubType().getName(), "sensor_msgs::msg::dds_::Image_");
  EXPECT_STREQ(geometry_msgs::msg::PoseStampedPubSubType().getName(), "geometry_msgs::msg::dds_::PoseStamped_");
  EXPECT_STREQ(uniwm::msg::KvBlockPubSubType().getName(), "uniwm::msg::KvBlock");
}

TEST(Idl, KvBlockIsBoundedAndKeyless) {
  uniwm::msg::KvBlockPubSubType type;
  EXPECT_FALSE(type.m_isGetKeyDefined);
  EXPECT_TRUE(type.is_bounded());
  EXPECT_GE(type.m_typeSize, uniwm::msg::KV_CHUNK_BYTES);
}

TEST(Idl, TruncatedPayloadIsRejected) {
  uniwm::msg::TokenSequencePubSubType type;
  uniwm::msg::TokenSequence in;
  in.header().frame_id("a frame id long enough to be cut");
  eprosima::fastrtps::rtps::SerializedPayload_t payload(type.getSerializedSizeProvider(&in)());
  ASSERT_TRUE(type.serialize(&in, &payload));
  payload.length = 14;  // cut inside the string
  uniwm::msg::TokenSequence out;
  EXPECT_FALSE(type.deserialize(&payload, &out));
}

}  // namespace
