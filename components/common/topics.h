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
    for (const char* svc : {"backbone", "memory", "tokenizer"}) {
      std::string cap = svc;
      cap[0] = static_cast<char>(std::toupper(cap[0]));
      const std::string base = std::string("uniwm/") + svc;
      t.push_back({"rq/" + base + "Request", "uniwm::msg::" + cap + "Request", "uniwm::msg::" + cap + "Request", Channel::Control});
      t.push_back({"rr/" + base + "Reply", "uniwm::msg::" + cap + "Reply", "uniwm::msg::" + cap + "Reply", Channel::Control});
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
