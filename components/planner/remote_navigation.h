#pragma once
// Runs episodes through the distributed system: the rollout engine (planner/) with the remote
// tokenizer, backbone and memory store, publishing episode control, one trajectory record and
// pose per step (rt/uniwm/pose, a ROS 2 geometry_msgs/PoseStamped topic) and the imagined next
// view (rt/uniwm/imagined_view, a ROS 2 sensor_msgs/Image topic).
// `uniwm navigate --remote` and the uniwm-planner node both use it, for benchmark episodes
// (navigate_remote) and for navigation requests from outside clients (navigation_service.h).
#include <CLI/CLI.hpp>
#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <nlohmann/json.hpp>

#include "Ros2MsgsPubSubTypes.h"
#include "components/common/node_runtime.h"
#include "components/common/remote_components.h"
#include "planner/evaluation.h"
#include "planner/model_bundle.h"

namespace uniwm::components {

struct RemoteNavigationOptions {
  ParticipantOptions participant;
  double discovery_seconds = 30;  // wait this long for each server at the start
  double call_timeout_seconds = 120;
  double resend_seconds = 5;
  int recorders = 0;  // wait for this many readers of the imagined views (recorders) before starting
};

void add_remote_options(CLI::App& cmd, RemoteNavigationOptions& o);

// The planner's side of the system: one participant, the remote components and the record
// writers. The constructor waits for the backbone, the memory store and the recorders asked for,
// rejoining the domain with a new participant each kRejoinAfter that one is missing. `bundle` is the model
// with the run's overrides applied: its memory settings are what the store must fuse with.
class RemoteSystem {
 public:
  // A server or a recorder asked for not matched this long (endpoints replaced meanwhile):
  // rejoin the domain with a new participant.
  static constexpr std::chrono::milliseconds kRejoinAfter = kRejoinDomainAfter;

  RemoteSystem(const planner::ModelBundle& bundle, const RemoteNavigationOptions& options);
  // Logs how long leaving the domain took (deleting a writer waits for its readers' acknowledgements).
  ~RemoteSystem();
  Participant& participant() { return *participant_; }
  // The remote components with the publishers wired to the episode hooks.
  planner::EvalComponents components();
  // Publishes episode control (start, end) and one trajectory record, pose and imagined view
  // per step.
  void episode_started(const planner::EpisodeRecord& record);
  void step_done(std::uint64_t episode, int step, const planner::RolloutStep& s);
  void episode_ended(const planner::EpisodeRecord& record);

 private:
  void control(const planner::EpisodeRecord& record, std::uint8_t command);
  struct Missing {
    std::string what, detail;  // "no uniwm-memory answered on domain 7", who matched so far
  };
  void join(const planner::ModelBundle& bundle, const RemoteNavigationOptions& options);
  std::optional<Missing> wait_until_complete(const RemoteNavigationOptions& options, std::chrono::milliseconds wait);
  void leave();
  bool wait_for_recorders(int n, std::chrono::milliseconds wait);
  void open_record_writers(int min_readers);

  std::unique_ptr<Participant> participant_;
  KvProvenance provenance_;  // shared by the backbone and memory clients
  std::unique_ptr<RemoteBackbone> backbone_;
  std::unique_ptr<RemoteMemoryStore> memory_;
  std::unique_ptr<RemoteImageTokenizer> tokenizer_;
  std::unique_ptr<Writer<uniwm::msg::EpisodeControlPubSubType>> episodes_;
  std::unique_ptr<Writer<uniwm::msg::TrajectoryRecordPubSubType>> records_;
  std::unique_ptr<Writer<geometry_msgs::msg::PoseStampedPubSubType>> poses_;
  std::unique_ptr<Writer<sensor_msgs::msg::ImagePubSubType>> views_;
  std::shared_ptr<const worldmodel::ImageTokenizer> images_;  // decodes imagined codes for views_
  double scale_ = 1.0;  // metres per normalised unit of the running episode
};

nlohmann::json navigate_remote(const planner::EvalConfig& config, const RemoteNavigationOptions& options);

}  // namespace uniwm::components
