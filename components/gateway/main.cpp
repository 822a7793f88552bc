// uniwm-gateway: the system's entry point for outside clients and its record of visited space.
// Navigation requests (rq/uniwm/navigateRequest: start view, goal view, start pose) are passed
// to a planner (uniwm-planner --serve) and its reply returned. An OctoMap OcTree per episode
// from the planner's poses; visited space, coverage and revisit statistics published on
// uniwm/diagnostics; .bt files for octovis.
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "components/common/conversions.h"
#include "components/common/endpoints.h"
#include "components/common/remote_components.h"
#include "components/common/node_runtime.h"
#include "gateway/visited_space.h"

using namespace uniwm;
using namespace uniwm::components;

namespace {

uniwm::msg::Diagnostic diagnostic(std::uint64_t episode, const gateway::VisitedStats& s, const std::string& message) {
  uniwm::msg::Diagnostic d;
  d.header().stamp(now_stamp());
  d.header().frame_id("map");
  d.level(0);
  d.name("uniwm-gateway/visited_space/" + std::to_string(episode));
  d.message(message);
  auto kv = [&](const std::string& k, const std::string& v) {
    uniwm::msg::KeyValue e;
    e.key(k);
    e.value(v);
    d.values().push_back(e);
  };
  kv("poses", std::to_string(s.poses));
  kv("revisits", std::to_string(s.revisits));
  kv("visited_voxels", std::to_string(s.visited_voxels));
  kv("coverage_m2", std::to_string(s.coverage_m2));
  kv("path_length_m", std::to_string(s.path_length_m));
  return d;
}

}  // namespace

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
    std::map<std::uint64_t, gateway::VisitedSpace> episodes;
    Writer<uniwm::msg::DiagnosticPubSubType> diagnostics(p, "uniwm/diagnostics", Channel::Control);
    Reader<uniwm::msg::EpisodeControlPubSubType> control(p, "uniwm/episode", Channel::Record, [&](auto&& r) {
      std::lock_guard lock(m);
      const auto id = r.sample.episode();
      if (r.sample.command() == uniwm::msg::EPISODE_START) {
        auto& v = episodes.insert_or_assign(id, gateway::VisitedSpace(resolution)).first->second;
        const auto start = from_pose_msg(r.sample.start_pose());
        v.add_pose(start.x, start.y);
        return;
      }
      auto it = episodes.find(id);
      if (it == episodes.end()) return;
      const auto path = std::filesystem::path(out) / (std::to_string(id) + ".bt");
      try {
        it->second.write_bt(path);
        diagnostics.write(diagnostic(id, it->second.stats(), "episode ended; " + path.string()));
      } catch (const std::exception& e) {
        log_line("uniwm-gateway", e.what());
      }
      episodes.erase(it);
    });
    Reader<uniwm::msg::TrajectoryRecordPubSubType> records(p, "uniwm/trajectory", Channel::Record, [&](auto&& r) {
      std::lock_guard lock(m);
      auto it = episodes.find(r.sample.episode());
      if (it == episodes.end() || r.sample.stop()) return;
      try {
        const auto pose = from_pose_msg(r.sample.pose());
        it->second.add_pose(pose.x, pose.y);
        diagnostics.write(diagnostic(r.sample.episode(), it->second.stats(), "step " + std::to_string(r.sample.step())));
      } catch (const std::exception& e) {
        log_line("uniwm-gateway", std::string("bad trajectory record: ") + e.what());
      }
    });
    NavigationClient planners(p, kPlannerService);
    CallOptions relay;
    relay.timeout = std::chrono::milliseconds(static_cast<long>(navigate_timeout * 1000));
    relay.resend_after = relay.timeout / 4;  // an episode takes a while; re-issue only to a replacement
    NavigationServer navigate(p, kNavigateService, [&](const uniwm::msg::NavigationRequest& rq, auto&&) {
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
    navigate.on_error = [](const std::string& m) { log_line("uniwm-gateway", "navigation request failed: " + m); };
    log_line("uniwm-gateway", "serving: navigation requests, OctoMaps to " + out);
    navigate.run(stop_requested());
    log_line("uniwm-gateway", "stopped");
  });
}
