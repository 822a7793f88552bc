#pragma once
// The IDL types cdr_fuzzer decodes, in the order of its first input byte; seed_corpus writes
// its seeds with the same byte, by the type an MCAP channel's schema names.
#include <array>
#include <string_view>

namespace uniwm::fuzz {

inline constexpr std::array<std::string_view, 26> kIdlTypes = {
    "uniwm::msg::TokenSequence",       "uniwm::msg::KvBlock",           "uniwm::msg::SamplingParams",
    "uniwm::msg::DecodingSettings",    "uniwm::msg::MemoryPart",        "uniwm::msg::BackboneRequest",
    "uniwm::msg::BackboneReply",       "uniwm::msg::MemoryRequest",     "uniwm::msg::FusionPick",
    "uniwm::msg::FusionSettings",      "uniwm::msg::MemoryReply",       "uniwm::msg::TokenizerRequest",
    "uniwm::msg::TokenizerReply",      "uniwm::msg::EpisodeControl",    "uniwm::msg::TrajectoryRecord",
    "uniwm::msg::NavigationRequest",   "uniwm::msg::NavigationReply",   "uniwm::msg::KeyValue",
    "uniwm::msg::Diagnostic",          "builtin_interfaces::msg::Time", "std_msgs::msg::Header",
    "geometry_msgs::msg::Point",       "geometry_msgs::msg::Quaternion", "geometry_msgs::msg::Pose",
    "geometry_msgs::msg::PoseStamped", "sensor_msgs::msg::Image",
};

}  // namespace uniwm::fuzz
