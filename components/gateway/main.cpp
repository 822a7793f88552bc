// uniwm-gateway: the system's entry point for outside clients and its record of visited space,
// a thin adapter from DDS to gateway/. Navigation requests (rq/uniwm/navigateRequest: start
// view, goal view, start pose) are checked (gateway/navigation_request.h), passed to a planner
// (uniwm-planner --serve) and its reply returned. Episode control and trajectory records feed
// the episode tracker (gateway/episode_tracker.h): an OctoMap OcTree per episode, diagnostics on
// uniwm/diagnostics, .bt files for octovis.
#include <mutex>

#include "components/common/conversions.h"
#include "components/common/endpoints.h"
#include "components/common/node_runtime.h"
#include "components/common/remote_components.h"
#include "gateway/episode_tracker.h"
#include "gateway/navigation_request.h"

using namespace uniwm;
using namespace uniwm::components;

int main(int argc, char** argv) {
  CLI::App app{"uniwm-gateway: OctoMap visited space per episode (uniwm/diagnostics, OUT/<episode>.bt)"};
  ParticipantOptions po;
  po.name = "uniwm-gateway";
  std::string out = "uniwm-octomaps";
  double resolution = 0.25;
  double navigate_timeout = 600;
  app.add_option("--out", out, "folder for the .bt files");
  app.add_option("--navigate-timeout", navigate_timeout, "seconds a planner may take for one navigation request")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--resolution", resolution, "voxel size in metres")->check(CLI::PositiveNumber);
  add_participant_options(app, po);
  return run_node("uniwm-gateway", app, argc, argv, [&] {
    std::filesystem::create_directories(out);
    Participant p(po);
    std::mutex m;
    gateway::EpisodeTracker tracker(out, resolution);
    Writer<uniwm::msg::DiagnosticPubSubType> diagnostics(p, "uniwm/diagnostics", Channel::Control);
    auto publish = [&](const std::optional<gateway::EpisodeDiagnostic>& d) {
      if (d) diagnostics.write(to_msg(*d));
    };
    Reader<uniwm::msg::EpisodeControlPubSubType> control(p, "uniwm/episode", Channel::Record, [&](auto&& r) {
      std::lock_guard lock(m);
      try {
        if (r.sample.command() != uniwm::msg::EPISODE_START) return publish(tracker.end(r.sample.episode()));
        const auto start = from_pose_msg(r.sample.start_pose());
        tracker.start(r.sample.episode(), start.x, start.y);
      } catch (const std::exception& e) {
        log_line("uniwm-gateway", std::string("episode control: ") + e.what());
      }
    });
    Reader<uniwm::msg::TrajectoryRecordPubSubType> records(p, "uniwm/trajectory", Channel::Record, [&](auto&& r) {
      std::lock_guard lock(m);
      try {
        const auto pose = from_pose_msg(r.sample.pose());
        publish(tracker.step(r.sample.episode(), r.sample.step(), pose.x, pose.y, r.sample.stop()));
      } catch (const std::exception& e) {
        log_line("uniwm-gateway", std::string("bad trajectory record: ") + e.what());
      }
    });
    NavigationClient planners(p, kPlannerService);
    CallOptions relay;
    relay.timeout = std::chrono::milliseconds(static_cast<long>(navigate_timeout * 1000));
    relay.resend_after = relay.timeout / 4;  // an episode takes a while; re-issue only to a replacement
    NavigationServer navigate(p, kNavigateService, [&](const uniwm::msg::NavigationRequest& rq, auto&&) {
      gateway::check_navigation_request(request_fields(rq));
      if (!planners.wait_for_server(std::chrono::seconds(5)))
        throw Error("gateway: no planner serves navigation requests on domain " + std::to_string(po.domain) +
                    " (start uniwm-planner --serve)");
      uniwm::msg::NavigationRequest forward = rq;
      forward.request_id(planners.next_request_id());
      const auto r = planners.call(forward, {}, relay);
      if (r.reply.status() != uniwm::msg::STATUS_OK) throw Error("planner (" + r.reply.server() + "): " + r.reply.error());
      NavigationServer::Answer a;
      a.reply = r.reply;
      return a;
    });
    serve_until_stopped("uniwm-gateway", navigate, "serving: navigation requests, OctoMaps to " + out);
  });
}
