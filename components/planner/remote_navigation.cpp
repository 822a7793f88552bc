#include "components/planner/remote_navigation.h"

#include <chrono>
#include <cstdio>
#include <thread>

#include "components/common/conversions.h"
#include "components/common/node_runtime.h"
#include "worldmodel/error.h"

namespace uniwm::components {

using json = nlohmann::json;

namespace {
// "1.25": seconds since t, for the log.
std::string seconds_since(std::chrono::steady_clock::time_point t) {
  char text[32];
  std::snprintf(text, sizeof text, "%.2f", std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count());
  return text;
}
}  // namespace

void add_remote_options(CLI::App& cmd, RemoteNavigationOptions& o) {
  add_participant_options(cmd, o.participant);
  cmd.add_option("--discovery-timeout", o.discovery_seconds, "seconds to wait for each server at the start")->capture_default_str();
  cmd.add_option("--call-timeout", o.call_timeout_seconds, "seconds before a request without reply fails")->capture_default_str();
  cmd.add_option("--resend-after", o.resend_seconds, "seconds before an unanswered request is re-issued")->capture_default_str();
  cmd.add_option("--wait-recorders", o.recorders,
                 "wait (up to --discovery-timeout) until this many recorders (uniwm-logger, or any reader of "
                 "rt/uniwm/imagined_view) have matched before the first request, so that a recording misses nothing")
      ->capture_default_str();
}

RemoteSystem::RemoteSystem(const planner::ModelBundle& bundle, const RemoteNavigationOptions& o) {
  const auto wait = std::chrono::milliseconds(static_cast<long>(o.discovery_seconds * 1000));
  const auto deadline = std::chrono::steady_clock::now() + wait;
  // Replacing endpoints repairs an endpoint pair that never matched; a participant pair whose
  // secure handshake stalled (docs/RELIABILITY.md) stays stalled until one side is a new
  // participant. Before any episode nothing has been written, so leaving the domain loses nothing.
  for (;;) {
    join(bundle, o);
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    const bool last_try = left <= kRejoinAfter;  // decided before the wait, which may end a tick short of the deadline
    const std::optional<Missing> missing = wait_until_complete(o, std::min<std::chrono::milliseconds>(kRejoinAfter, left));
    if (!missing) return;
    if (last_try)
      throw Error(missing->what + " within " + std::to_string(static_cast<int>(o.discovery_seconds)) + " s (" + missing->detail + ")");
    log_line("uniwm-planner", missing->what + " after " + std::to_string(std::chrono::duration_cast<std::chrono::seconds>(kRejoinAfter).count()) +
                                  " s (" + missing->detail + "): rejoining the domain with a new participant");
    leave();
  }
}

// A participant, the remote components and the record writers.
void RemoteSystem::join(const planner::ModelBundle& bundle, const RemoteNavigationOptions& o) {
  const int heads = bundle.model->config().num_key_value_heads;
  CallOptions call;
  call.timeout = std::chrono::milliseconds(static_cast<long>(o.call_timeout_seconds * 1000));
  call.resend_after = std::chrono::milliseconds(static_cast<long>(o.resend_seconds * 1000));
  participant_ = std::make_unique<Participant>(o.participant);
  Participant& p = *participant_;
  backbone_ = std::make_unique<RemoteBackbone>(p, heads, &provenance_, call);
  memory_ = std::make_unique<RemoteMemoryStore>(p, heads, bundle.memory, &provenance_, call);
  tokenizer_ = std::make_unique<RemoteImageTokenizer>(p, bundle.images, call);
  open_record_writers(0);
  images_ = bundle.images;
  auto log = [](const std::string& m) { log_line("uniwm-planner", m); };
  backbone_->client().set_event_log([log](const std::string& m) { log("backbone: " + m); });
  memory_->client().set_event_log([log](const std::string& m) { log("memory: " + m); });
  tokenizer_->client().set_event_log([log](const std::string& m) { log("tokenizer: " + m); });
}

// Waits up to `wait` for the backbone, the memory store and the recorders asked for; says what
// is still missing.
std::optional<RemoteSystem::Missing> RemoteSystem::wait_until_complete(const RemoteNavigationOptions& o, std::chrono::milliseconds wait) {
  const auto started = std::chrono::steady_clock::now(), deadline = started + wait;
  auto left = [&] { return std::max(std::chrono::milliseconds(0), std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now())); };
  const std::string domain = " on domain " + std::to_string(o.participant.domain);
  // Each server found is logged with the time it took: under load, discovery is where a start
  // spends its time.
  auto find = [&](auto& client, const std::string& node) -> std::optional<Missing> {
    if (!client.wait_for_server(left())) return Missing{"no " + node + " answered" + domain, client.describe_servers()};
    log_line("uniwm-planner", "found " + node + " " + seconds_since(started) + " s after joining the domain (" + client.describe_servers() + ")");
    return std::nullopt;
  };
  if (auto m = find(backbone_->client(), "uniwm-backbone")) return m;
  if (auto m = find(memory_->client(), "uniwm-memory")) return m;
  if (o.recorders <= 0 || wait_for_recorders(o.recorders, left())) return std::nullopt;
  return Missing{std::to_string(o.recorders) + " recorder(s) asked for (--wait-recorders), " + std::to_string(views_->matched()) + " matched" + domain,
                 "readers of the episodes, records, poses, views: " + std::to_string(episodes_->matched()) + ", " +
                     std::to_string(records_->matched()) + ", " + std::to_string(poses_->matched()) + ", " + std::to_string(views_->matched())};
}

// Deletes the endpoints before their participant, writers first.
void RemoteSystem::leave() {
  views_.reset();
  poses_.reset();
  records_.reset();
  episodes_.reset();
  tokenizer_.reset();
  memory_.reset();
  backbone_.reset();
  participant_.reset();
}

// Every record writer must reach the recorders. Each 5 s that one has fewer readers than asked
// for, it is replaced: under load, Fast DDS Security has been seen to leave one endpoint pair of
// two authenticated participants unmatched for good, and a new endpoint is announced and keyed
// afresh (docs/RELIABILITY.md). Before any episode nothing has been written, so none is lost.
bool RemoteSystem::wait_for_recorders(int n, std::chrono::milliseconds wait) {
  const auto deadline = std::chrono::steady_clock::now() + wait;
  auto reached = [&] { return episodes_->matched() >= n && records_->matched() >= n && poses_->matched() >= n && views_->matched() >= n; };
  for (;;) {
    const auto slice = std::min<std::chrono::milliseconds>(
        std::chrono::seconds(5), std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()));
    views_->wait_for_readers(n, std::max(slice, std::chrono::milliseconds(0)));
    for (int i = 0; i < 100 && !reached() && views_->matched() >= n; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    if (reached()) return true;
    if (std::chrono::steady_clock::now() >= deadline) return false;
    log_line("uniwm-planner", "recorders: a record writer has fewer than " + std::to_string(n) + " readers; replacing it");
    open_record_writers(n);
  }
}

// Creates the record writers, or replaces those with fewer than `min_readers` readers.
void RemoteSystem::open_record_writers(int min_readers) {
  Participant& p = *participant_;
  auto replace = [&](auto& writer, auto make) {
    if (!writer || writer->matched() < min_readers) {
      writer.reset();
      writer = make();
    }
  };
  // Durable records: a logger or gateway that matches late still receives the episode so far.
  replace(episodes_, [&] { return std::make_unique<Writer<uniwm::msg::EpisodeControlPubSubType>>(p, "uniwm/episode", Channel::Record); });
  replace(records_, [&] { return std::make_unique<Writer<uniwm::msg::TrajectoryRecordPubSubType>>(p, "uniwm/trajectory", Channel::Record); });
  replace(poses_, [&] { return std::make_unique<Writer<geometry_msgs::msg::PoseStampedPubSubType>>(p, "rt/uniwm/pose", Channel::Record); });
  // Views are for watching (rviz, Foxglove): volatile, so a writer never holds a history of images.
  replace(views_, [&] { return std::make_unique<Writer<sensor_msgs::msg::ImagePubSubType>>(p, "rt/uniwm/imagined_view", Channel::Control); });
}

RemoteSystem::~RemoteSystem() {
  const auto started = std::chrono::steady_clock::now();
  leave();
  log_line("uniwm-planner", "left the domain in " + seconds_since(started) + " s");
}

void RemoteSystem::control(const planner::EpisodeRecord& r, std::uint8_t command) {
  uniwm::msg::EpisodeControl m;
  m.header().stamp(now_stamp());
  m.header().frame_id("map");
  m.episode(r.episode);
  m.command(command);
  m.dataset(r.dataset);
  m.trajectory(r.trajectory);
  m.variant(r.variant);
  m.start_pose(to_pose_msg(r.start));
  if (r.goal) m.goal_pose(to_pose_msg(*r.goal));
  episodes_->write(m);
}

void RemoteSystem::episode_started(const planner::EpisodeRecord& r) {
  scale_ = r.step_length;
  control(r, uniwm::msg::EPISODE_START);
}

void RemoteSystem::step_done(std::uint64_t episode, int t, const planner::RolloutStep& s) {
  uniwm::msg::TrajectoryRecord r;
  r.header().stamp(now_stamp());
  r.header().frame_id("map");
  r.episode(episode);
  r.step(t);
  r.stop(s.stop);
  r.action({s.action[0], s.action[1], s.action[2]});
  const auto pose = to_pose_msg({s.pose.x * scale_, s.pose.y * scale_, s.pose.yaw});
  r.pose(pose);
  r.imagined(std::vector<int32_t>(s.imagined.begin(), s.imagined.end()));
  r.seconds(s.seconds);
  records_->write(r);
  poses_->write(pose);
  if (!s.imagined.empty()) {
    // The same tokenizer the node serves (checked on the first remote call), decoded here: a
    // picture for viewers is not worth a request per step.
    auto view = to_image_msg(images_->decode(s.imagined), "camera");
    view.header().stamp(pose.header().stamp());
    views_->write(view);
  }
}

void RemoteSystem::episode_ended(const planner::EpisodeRecord& r) { control(r, uniwm::msg::EPISODE_END); }

planner::EvalComponents RemoteSystem::components() {
  planner::EvalComponents comps;
  comps.backbone = backbone_.get();
  comps.memory = memory_.get();
  comps.tokenizer = tokenizer_.get();
  comps.hooks.on_start = [this](const planner::EpisodeRecord& r) { episode_started(r); };
  comps.hooks.on_step = [this](std::uint64_t episode, int t, const planner::RolloutStep& s) { step_done(episode, t, s); };
  comps.hooks.on_end = [this](const planner::EpisodeRecord& r) { episode_ended(r); };
  return comps;
}

json navigate_remote(const planner::EvalConfig& config, const RemoteNavigationOptions& o) {
  if (!config.baseline.empty()) throw UsageError("--baseline runs in process only (the backbone node hosts one model)");
  worldmodel::set_num_threads(config.threads);
  const auto models = planner::EvalModels::load(config);
  RemoteSystem system(models.main, o);
  return planner::evaluate(config, models, system.components());
}

}  // namespace uniwm::components
