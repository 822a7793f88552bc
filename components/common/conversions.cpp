#include "components/common/conversions.h"

#include <chrono>
#include <cmath>
#include <cstring>
#include <opencv2/imgproc.hpp>

#include "worldmodel/error.h"

namespace uniwm::components {

builtin_interfaces::msg::Time now_stamp() {
  const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
  builtin_interfaces::msg::Time t;
  t.sec(static_cast<int32_t>(ns / 1000000000));
  t.nanosec(static_cast<uint32_t>(ns % 1000000000));
  return t;
}

sensor_msgs::msg::Image to_image_msg(const cv::Mat& bgr, const std::string& frame_id) {
  if (bgr.empty() || bgr.type() != CV_8UC3) throw Error("image message: expected a non-empty 8-bit 3-channel image");
  const cv::Mat c = bgr.isContinuous() ? bgr : bgr.clone();
  sensor_msgs::msg::Image m;
  m.header().stamp(now_stamp());
  m.header().frame_id(frame_id);
  m.height(static_cast<uint32_t>(c.rows));
  m.width(static_cast<uint32_t>(c.cols));
  m.encoding("bgr8");
  m.is_bigendian(0);
  m.step(static_cast<uint32_t>(c.cols * 3));
  m.data(std::vector<uint8_t>(c.data, c.data + c.total() * 3));
  return m;
}

cv::Mat from_image_msg(const sensor_msgs::msg::Image& m) {
  const std::string& e = m.encoding();
  const int channels = (e == "bgr8" || e == "rgb8") ? 3 : e == "mono8" ? 1 : 0;
  if (!channels) throw Error("image message: field 'encoding' is '" + e + "' (bgr8, rgb8 or mono8 expected)");
  if (m.height() == 0 || m.width() == 0 || m.height() > 16384 || m.width() > 16384)
    throw Error("image message: fields 'height' x 'width' " + std::to_string(m.height()) + " x " + std::to_string(m.width()) + " out of range");
  if (m.step() < m.width() * channels) throw Error("image message: field 'step' is smaller than width x channels");
  if (m.data().size() != static_cast<std::size_t>(m.step()) * m.height())
    throw Error("image message: field 'data' has " + std::to_string(m.data().size()) + " bytes, step x height is " +
                std::to_string(static_cast<std::size_t>(m.step()) * m.height()));
  cv::Mat view(static_cast<int>(m.height()), static_cast<int>(m.width()), channels == 3 ? CV_8UC3 : CV_8UC1,
               const_cast<uint8_t*>(m.data().data()), m.step());
  cv::Mat out;
  if (e == "rgb8") cv::cvtColor(view, out, cv::COLOR_RGB2BGR);
  else if (e == "mono8") cv::cvtColor(view, out, cv::COLOR_GRAY2BGR);
  else out = view.clone();
  return out;
}

geometry_msgs::msg::PoseStamped to_pose_msg(const dataset::Pose2& p, const std::string& frame_id) {
  geometry_msgs::msg::PoseStamped m;
  m.header().stamp(now_stamp());
  m.header().frame_id(frame_id);
  m.pose().position().x(p.x);
  m.pose().position().y(p.y);
  m.pose().position().z(0);
  m.pose().orientation().x(0);
  m.pose().orientation().y(0);
  m.pose().orientation().z(std::sin(p.yaw / 2));
  m.pose().orientation().w(std::cos(p.yaw / 2));
  return m;
}

dataset::Pose2 from_pose_msg(const geometry_msgs::msg::PoseStamped& m) {
  const auto& q = m.pose().orientation();
  const double yaw = std::atan2(2 * (q.w() * q.z() + q.x() * q.y()), 1 - 2 * (q.y() * q.y() + q.z() * q.z()));
  return {m.pose().position().x(), m.pose().position().y(), yaw};
}

uniwm::msg::DecodingSettings to_msg(const worldmodel::DecodingSettings& d) {
  uniwm::msg::DecodingSettings m;
  m.sampling().temperature(d.sampling.temperature);
  m.sampling().top_k(d.sampling.top_k);
  m.sampling().top_p(d.sampling.top_p);
  m.sampling().seed(d.sampling.seed);
  m.stop_threshold(d.stop_threshold);
  m.bin_choice(d.bins == worldmodel::BinChoice::Median ? uniwm::msg::BIN_CHOICE_MEDIAN
               : d.bins == worldmodel::BinChoice::Mean ? uniwm::msg::BIN_CHOICE_MEAN
                                                       : uniwm::msg::BIN_CHOICE_MODE);
  m.image_code_choice(d.codes == worldmodel::CodeChoice::NearestMean ? uniwm::msg::IMAGE_CODE_CHOICE_NEAREST_MEAN
                                                                     : uniwm::msg::IMAGE_CODE_CHOICE_MODE);
  return m;
}

worldmodel::DecodingSettings from_msg(const uniwm::msg::DecodingSettings& m) {
  worldmodel::DecodingSettings d;
  const auto& s = m.sampling();
  d.sampling = {s.temperature(), s.top_k(), s.top_p(), s.seed()};
  d.stop_threshold = m.stop_threshold();
  switch (m.bin_choice()) {
    case uniwm::msg::BIN_CHOICE_MODE: d.bins = worldmodel::BinChoice::Mode; break;
    case uniwm::msg::BIN_CHOICE_MEDIAN: d.bins = worldmodel::BinChoice::Median; break;
    case uniwm::msg::BIN_CHOICE_MEAN: d.bins = worldmodel::BinChoice::Mean; break;
    default:
      throw Error("field 'decoding.bin_choice' " + std::to_string(m.bin_choice()) + " is not mode (0), median (1) or mean (2)");
  }
  switch (m.image_code_choice()) {
    case uniwm::msg::IMAGE_CODE_CHOICE_MODE: d.codes = worldmodel::CodeChoice::Mode; break;
    case uniwm::msg::IMAGE_CODE_CHOICE_NEAREST_MEAN: d.codes = worldmodel::CodeChoice::NearestMean; break;
    default:
      throw Error("field 'decoding.image_code_choice' " + std::to_string(m.image_code_choice()) + " is not mode (0) or nearest_mean (1)");
  }
  d.validate("decoding");
  return d;
}

uniwm::msg::FusionSettings to_msg(const memory::MemoryConfig& c) {
  uniwm::msg::FusionSettings m;
  m.layers(std::vector<int32_t>(c.layers.begin(), c.layers.end()));
  m.top_k(c.top_k);
  m.gamma(c.gamma);
  m.history_scale(c.history_scale);
  m.current_scale(c.current_scale);
  m.current_span_only(c.current_span_only);
  m.replace_queries(c.replace_queries);
  m.published_quirks(c.published_quirks);
  return m;
}

memory::MemoryConfig from_msg(const uniwm::msg::FusionSettings& m) {
  memory::MemoryConfig c;
  c.layers.assign(m.layers().begin(), m.layers().end());
  c.top_k = m.top_k();
  c.gamma = m.gamma();
  c.history_scale = m.history_scale();
  c.current_scale = m.current_scale();
  c.current_span_only = m.current_span_only();
  c.replace_queries = m.replace_queries();
  c.published_quirks = m.published_quirks();
  return c;
}

gateway::NavigationRequestFields request_fields(const uniwm::msg::NavigationRequest& rq) {
  auto shape = [](const sensor_msgs::msg::Image& m) { return gateway::ImageShape{m.width(), m.height(), m.encoding(), m.data().size(), m.step()}; };
  const auto& q = rq.start_pose().pose().orientation();
  const double yaw = std::atan2(2 * (q.w() * q.z() + q.x() * q.y()), 1 - 2 * (q.y() * q.y() + q.z() * q.z()));
  return {shape(rq.start()), shape(rq.goal()), rq.start_pose().pose().position().x(), rq.start_pose().pose().position().y(), yaw,
          rq.step_length(), rq.max_steps(), rq.memory()};
}

uniwm::msg::Diagnostic to_msg(const gateway::EpisodeDiagnostic& d) {
  uniwm::msg::Diagnostic m;
  m.header().stamp(now_stamp());
  m.header().frame_id("map");
  m.level(0);
  m.name(d.name);
  m.message(d.message);
  for (const auto& [key, value] : d.values()) {
    uniwm::msg::KeyValue e;
    e.key(key);
    e.value(value);
    m.values().push_back(e);
  }
  return m;
}

}  // namespace uniwm::components
