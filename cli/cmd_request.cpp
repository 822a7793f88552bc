// uniwm request: what an outside client does. Sends one navigation request (start view, goal
// view, start pose in metres, step length) to uniwm-gateway and prints a one-line summary of
// the episode (with --json, the planned trajectory as JSON). The views come from image files,
// or from a trajectory of a dataset folder (its first and last frames, its start pose and its
// goal pose, as `uniwm eval` uses them; a benchmark v2 trajectory gives the task starting at
// --first-frame, as evaluation cuts it).
#include <cmath>
#include <cstdio>
#include <iostream>
#include <optional>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "components/common/conversions.h"
#include "components/common/node_runtime.h"
#include "components/common/remote_components.h"
#include "dataset/preprocess.h"
#include "planner/sim_views.h"
#include "worldmodel/error.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::cli {

namespace {

struct RequestOptions {
  std::string data, trajectory, start, goal;
  std::optional<int> first_frame;  // the task of a v2 trajectory; default: its first
  std::vector<double> pose;
  double step_length = 0;
  int max_steps = 20;
  std::string memory = "intra+cross";
  double timeout = 600;
  bool json = false;
  double resend_after = 0;  // 0: a quarter of the timeout
  components::ParticipantOptions participant;
};

struct Built {
  uniwm::msg::NavigationRequest request;
  std::optional<dataset::Pose2> goal;  // metres, when the trajectory gives it
};

// The trajectory's episode as evaluation sees it: its first task (benchmark v2 cuts each
// trajectory into tasks), or the one that starts at `first_frame`.
dataset::Episode task_of(const std::string& data, const std::string& trajectory, std::optional<int> first_frame) {
  std::vector<dataset::Episode> named;
  for (auto& e : dataset::load_episodes(data))
    if (e.trajectory == trajectory) named.push_back(std::move(e));
  if (named.empty()) throw Error(data + ": no trajectory named '" + trajectory + "'");
  auto tasks = planner::episodes_as_tasks(data, std::move(named));
  if (!first_frame) return std::move(tasks.front());
  std::string starts;
  for (auto& t : tasks) {
    if (t.first_frame == *first_frame) return std::move(t);
    starts += (starts.empty() ? "" : ", ") + std::to_string(t.first_frame);
  }
  throw Error(data + ": trajectory '" + trajectory + "' has no task starting at frame " + std::to_string(*first_frame) +
              " (its tasks start at " + starts + ")");
}

Built build_request(const RequestOptions& o) {
  uniwm::msg::NavigationRequest rq;
  std::optional<dataset::Pose2> goal_pose;
  cv::Mat start, goal;
  dataset::Pose2 pose;
  double step_length = o.step_length;
  if (!o.data.empty()) {
    if (!o.start.empty() || !o.goal.empty() || !o.pose.empty())
      throw UsageError("give either --data with --trajectory, or --start, --goal and --pose");
    const dataset::Episode task = task_of(o.data, o.trajectory, o.first_frame);
    const auto it = &task;
    start = worldmodel::read_image(it->frames.front());
    goal = worldmodel::read_image(it->frames.back());
    if (step_length <= 0) step_length = it->step_length;
    pose = {it->poses.front().x * step_length, it->poses.front().y * step_length, it->poses.front().yaw};
    goal_pose = dataset::Pose2{it->poses.back().x * step_length, it->poses.back().y * step_length, it->poses.back().yaw};
  } else {
    if (o.start.empty() || o.goal.empty() || o.pose.size() != 3 || o.step_length <= 0)
      throw UsageError("give --start, --goal, --pose X Y YAW and --step-length (or --data with --trajectory)");
    start = worldmodel::read_image(o.start);
    goal = worldmodel::read_image(o.goal);
    pose = {o.pose[0], o.pose[1], o.pose[2]};
  }
  rq.client(o.participant.name + (o.trajectory.empty() ? "" : "/" + o.trajectory) + (o.first_frame ? "@" + std::to_string(*o.first_frame) : ""));
  rq.start(components::to_image_msg(start));
  rq.goal(components::to_image_msg(goal));
  rq.start_pose(components::to_pose_msg(pose));
  rq.step_length(step_length);
  rq.max_steps(o.max_steps);
  rq.memory(o.memory);
  return {rq, goal_pose};
}

// "reached the goal (0.31 m from it) and stopped after 8 steps", as `uniwm eval` scores an
// episode (success within one step length of the goal).
std::string summary(const uniwm::msg::NavigationReply& r, const std::optional<dataset::Pose2>& goal, double step_length) {
  const int steps = static_cast<int>(r.actions().size() / 3);
  const auto last = r.poses().empty() ? dataset::Pose2{} : components::from_pose_msg(r.poses().back());
  const std::string ending = std::string(r.stopped() ? "stopped" : "did not stop") + " after " + std::to_string(steps) + " steps";
  char where[96];
  if (!goal) {
    std::snprintf(where, sizeof where, " at (%.2f, %.2f, yaw %.2f)", last.x, last.y, last.yaw);
    return "episode " + std::to_string(r.episode()) + ": " + ending + where;
  }
  const double d = std::hypot(last.x - goal->x, last.y - goal->y);
  std::snprintf(where, sizeof where, "%.2f m from it", d);
  return "episode " + std::to_string(r.episode()) + ": " + (d <= step_length ? "reached the goal (" : "missed the goal (") + where + ") and " +
         ending;
}

}  // namespace

void add_request_command(CLI::App& app, Action& run) {
  auto* cmd = app.add_subcommand("request", "Send a navigation request (start view, goal view, start pose) to uniwm-gateway; print how the episode ended (--json: the trajectory)");
  auto o = std::make_shared<RequestOptions>();
  o->participant.name = "uniwm-request";
  cmd->add_option("--data", o->data, "dataset folder to take the views and start pose from")->check(CLI::ExistingDirectory);
  cmd->add_option("--trajectory", o->trajectory, "trajectory of --data");
  cmd->add_option("--first-frame", o->first_frame, "benchmark v2: the task of --trajectory that starts at this frame (default: its first)");
  cmd->add_option("--start", o->start, "start view (image file)")->check(CLI::ExistingFile);
  cmd->add_option("--goal", o->goal, "goal view (image file)")->check(CLI::ExistingFile);
  cmd->add_option("--pose", o->pose, "start pose: x y (metres) yaw (radians)")->expected(3);
  cmd->add_option("--step-length", o->step_length, "metres per normalised action unit (the robot's average step; default with --data: the dataset's)");
  cmd->add_option("--max-steps", o->max_steps, "step limit")->capture_default_str();
  cmd->add_option("--memory", o->memory, "none, intra or intra+cross")->capture_default_str();
  cmd->add_option("--timeout", o->timeout, "seconds to wait for the gateway and the reply")->capture_default_str();
  cmd->add_flag("--json", o->json, "print the trajectory (episode, stopped, server, poses, actions) as JSON instead of a summary");
  cmd->add_option("--resend-after", o->resend_after, "re-issue the request after this many seconds without a reply (default: a quarter of --timeout)")
      ->check(CLI::PositiveNumber);
  components::add_participant_options(*cmd, o->participant);
  cmd->callback([&run, o] {
    run = [o] {
      if (!o->data.empty() && o->trajectory.empty()) throw UsageError("--data needs --trajectory");
      auto [rq, goal] = build_request(*o);
      components::Participant p(o->participant);
      components::NavigationClient gateway(p, components::kNavigateService);
      const auto wait = std::chrono::milliseconds(static_cast<long>(o->timeout * 1000));
      if (!gateway.wait_for_server(wait))
        throw Error("no uniwm-gateway answered on domain " + std::to_string(o->participant.domain));
      components::CallOptions call;
      call.timeout = wait;
      call.resend_after = o->resend_after > 0 ? std::chrono::milliseconds(static_cast<long>(o->resend_after * 1000)) : wait / 4;
      rq.request_id(gateway.next_request_id());
      const auto r = gateway.call(rq, {}, call);
      if (r.reply.status() != uniwm::msg::STATUS_OK) throw Error("gateway (" + r.reply.server() + "): " + r.reply.error());
      nlohmann::json out = {{"episode", r.reply.episode()}, {"stopped", r.reply.stopped()}, {"server", r.reply.server()}};
      out["poses"] = nlohmann::json::array();
      for (const auto& m : r.reply.poses()) {
        const auto q = components::from_pose_msg(m);
        out["poses"].push_back({q.x, q.y, q.yaw});
      }
      out["actions"] = nlohmann::json::array();
      const auto& a = r.reply.actions();
      for (std::size_t i = 0; i + 2 < a.size(); i += 3) out["actions"].push_back({a[i], a[i + 1], a[i + 2]});
      if (r.reply.stopped()) out["actions"].push_back("Stop");  // as in trajectories.jsonl: the decision ends the list
      std::cout << (o->json ? out.dump() : summary(r.reply, goal, rq.step_length())) << "\n";
    };
  });
}

}  // namespace uniwm::cli
