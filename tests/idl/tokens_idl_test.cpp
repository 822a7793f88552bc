// Proves the IDL pipeline: a fastddsgen-generated type serializes and deserializes through
// its Fast DDS type support exactly.
#include <gtest/gtest.h>

#include <fastdds/rtps/common/SerializedPayload.h>

#include "TokensPubSubTypes.h"

namespace {

uniwm::msg::TokenSequence sample() {
  uniwm::msg::TokenSequence s;
  s.stamp().sec(1700000000);
  s.stamp().nanosec(123456789u);
  s.source("tokenizer");
  s.episode(42);
  s.step(7);
  s.ids({0, 17, 5, 1023, -1, 2147483647});
  return s;
}

TEST(TokensIdl, SerializeDeserializeRoundTrip) {
  uniwm::msg::TokenSequencePubSubType type;
  auto in = sample();
  const uint32_t size = type.getSerializedSizeProvider(&in)();
  eprosima::fastrtps::rtps::SerializedPayload_t payload(size);
  ASSERT_TRUE(type.serialize(&in, &payload));
  EXPECT_LE(payload.length, size);
  EXPECT_GT(payload.length, 6u * 4u);

  uniwm::msg::TokenSequence out;
  ASSERT_TRUE(type.deserialize(&payload, &out));
  EXPECT_EQ(out, in);
  EXPECT_EQ(out.ids().back(), 2147483647);
  EXPECT_EQ(out.source(), "tokenizer");
  EXPECT_EQ(out.stamp().nanosec(), 123456789u);
}

TEST(TokensIdl, TypeNameIsQualified) {
  uniwm::msg::TokenSequencePubSubType type;
  EXPECT_STREQ(type.getName(), "uniwm::msg::TokenSequence");
}

TEST(TokensIdl, TruncatedPayloadIsRejected) {
  uniwm::msg::TokenSequencePubSubType type;
  auto in = sample();
  eprosima::fastrtps::rtps::SerializedPayload_t payload(type.getSerializedSizeProvider(&in)());
  ASSERT_TRUE(type.serialize(&in, &payload));
  payload.length = 12;  // cut inside the string
  uniwm::msg::TokenSequence out;
  EXPECT_FALSE(type.deserialize(&payload, &out));
}

}  // namespace
