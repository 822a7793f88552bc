#pragma once
// Every topic of the system with its DDS type name (what matching uses) and IDL type name (what
// an MCAP omgidl schema names); the logger records them all and replay republishes them.
#include <string>
#include <vector>

#include "components/common/participant.h"

namespace uniwm::components {

struct TopicInfo {
  std::string topic;
  std::string dds_type;
  std::string idl_type;
  Channel channel;
};

inline const std::vector<TopicInfo>& all_topics() {
  static const std::vector<TopicInfo> topics = [] {
    std::vector<TopicInfo> t;
    // Every request/reply service (its Kv topics too), with the stem of its IDL types.
    const std::pair<const char*, const char*> services[] = {
        {"backbone", "Backbone"}, {"memory", "Memory"}, {"tokenizer", "Tokenizer"}, {"navigate", "Navigation"}, {"planner", "Navigation"}};
    for (const auto& [svc, stem] : services) {
      const std::string base = std::string("uniwm/") + svc, type = std::string("uniwm::msg::") + stem;
      t.push_back({"rq/" + base + "Request", type + "Request", type + "Request", Channel::Control});
      t.push_back({"rr/" + base + "Reply", type + "Reply", type + "Reply", Channel::Control});
      t.push_back({"rq/" + base + "Kv", "uniwm::msg::KvBlock", "uniwm::msg::KvBlock", Channel::Bulk});
      t.push_back({"rr/" + base + "Kv", "uniwm::msg::KvBlock", "uniwm::msg::KvBlock", Channel::Bulk});
    }
    t.push_back({"uniwm/episode", "uniwm::msg::EpisodeControl", "uniwm::msg::EpisodeControl", Channel::Record});
    t.push_back({"uniwm/trajectory", "uniwm::msg::TrajectoryRecord", "uniwm::msg::TrajectoryRecord", Channel::Record});
    t.push_back({"uniwm/diagnostics", "uniwm::msg::Diagnostic", "uniwm::msg::Diagnostic", Channel::Control});
    t.push_back({"rt/uniwm/pose", "geometry_msgs::msg::dds_::PoseStamped_", "geometry_msgs::msg::PoseStamped", Channel::Record});
    t.push_back({"rt/uniwm/imagined_view", "sensor_msgs::msg::dds_::Image_", "sensor_msgs::msg::Image", Channel::Control});
    return t;
  }();
  return topics;
}

}  // namespace uniwm::components
