#pragma once
// Between library values and DDS messages: images (sensor_msgs/Image, bgr8), poses
// (geometry_msgs/PoseStamped, yaw as a quaternion about z), times, decoding and fusion settings.
#include <opencv2/core.hpp>

#include "Ros2MsgsPubSubTypes.h"
#include "UniwmPubSubTypes.h"
#include "dataset/preprocess.h"
#include "gateway/episode_tracker.h"
#include "gateway/navigation_request.h"
#include "memory/hierarchical_memory.h"
#include "worldmodel/generation.h"

namespace uniwm::components {

builtin_interfaces::msg::Time now_stamp();
sensor_msgs::msg::Image to_image_msg(const cv::Mat& bgr, const std::string& frame_id = "camera");
// Throws uniwm::Error naming the field when the message is not a consistent 8-bit image.
cv::Mat from_image_msg(const sensor_msgs::msg::Image& m);
geometry_msgs::msg::PoseStamped to_pose_msg(const dataset::Pose2& p, const std::string& frame_id = "map");
dataset::Pose2 from_pose_msg(const geometry_msgs::msg::PoseStamped& m);
uniwm::msg::DecodingSettings to_msg(const worldmodel::DecodingSettings& d);
// Throws uniwm::Error naming the field ('decoding.stop_threshold', ...) when a value is invalid.
worldmodel::DecodingSettings from_msg(const uniwm::msg::DecodingSettings& m);
uniwm::msg::FusionSettings to_msg(const memory::MemoryConfig& c);
gateway::NavigationRequestFields request_fields(const uniwm::msg::NavigationRequest& rq);
uniwm::msg::Diagnostic to_msg(const gateway::EpisodeDiagnostic& d);
memory::MemoryConfig from_msg(const uniwm::msg::FusionSettings& m);

}  // namespace uniwm::components
