#include "components/planner/navigation_service.h"

#include <cmath>

#include "components/common/conversions.h"
#include "planner/rollout.h"
#include "worldmodel/error.h"

namespace uniwm::components {

using json = nlohmann::json;

namespace {

cv::Mat image_field(const sensor_msgs::msg::Image& m, const char* field) {
  try {
    return from_image_msg(m);
  } catch (const Error& e) {
    throw Error(std::string("navigation request: field '") + field + "': " + e.what());
  }
}

}  // namespace

NavigationService::NavigationService(const planner::ModelBundle& bundle, RemoteSystem& system)
    : bundle_(bundle), system_(system), components_(system.components()) {}

NavigationServer::Answer NavigationService::handle(const uniwm::msg::NavigationRequest& rq) {
  gateway::check_navigation_request(request_fields(rq));
  planner::MemoryMode mode;
  try {
    mode = planner::parse_memory_mode(rq.memory().empty() ? "intra+cross" : rq.memory());
  } catch (const Error& e) {
    throw Error(std::string("navigation request: field 'memory': ") + e.what());
  }
  const cv::Mat start = image_field(rq.start(), "start");
  const cv::Mat goal = image_field(rq.goal(), "goal");
  dataset::Pose2 pose;
  try {
    pose = from_pose_msg(rq.start_pose());
  } catch (const Error& e) {
    throw Error(std::string("navigation request: field 'start_pose': ") + e.what());
  }
  const double scale = rq.step_length();
  planner::RolloutConfig rc = planner::rollout_config(bundle_, mode, rq.max_steps());

  planner::RolloutInputs in;
  in.start = components_.tokenizer->encode(start);
  in.goal = components_.tokenizer->encode(goal);
  in.start_pose = {pose.x / scale, pose.y / scale, pose.yaw};
  in.episode = planner::episode_id("request", std::to_string(rq.request_id()), rq.client());
  planner::EpisodeRecord record;
  record.dataset = "request";
  record.trajectory = rq.client().empty() ? std::to_string(rq.request_id()) : rq.client();
  record.variant = "uniwm/" + planner::memory_mode_name(rc.memory);
  record.episode = in.episode;
  record.start = pose;
  record.step_length = scale;
  rc.on_step = [&](int t, const planner::RolloutStep& s) { system_.step_done(in.episode, t, s); };
  system_.episode_started(record);
  const planner::RolloutContext ctx{bundle_.vocab, bundle_.text, bundle_.prompt_template, components_.tokenizer, bundle_.world_anchor};
  const planner::RolloutResult r = planner::rollout(ctx, *components_.backbone, *components_.memory, in, rc);
  system_.episode_ended(record);

  NavigationServer::Answer a;
  a.reply.episode(in.episode);
  a.reply.stopped(r.stopped);
  for (const auto& p : r.poses) a.reply.poses().push_back(to_pose_msg({p.x * scale, p.y * scale, p.yaw}));
  for (const auto& s : r.steps) {
    if (s.stop) continue;
    for (int k = 0; k < 3; ++k) a.reply.actions().push_back(s.action[k]);
  }
  return a;
}

}  // namespace uniwm::components
