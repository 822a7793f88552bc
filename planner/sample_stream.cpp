#include "planner/sample_stream.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "planner/augmentation.h"

namespace uniwm::planner {

void add_planner_sample(std::vector<dataset::PlannerSample>& pool, const dataset::PlannerSample& s, int turn_repeats) {
  const bool turns = !s.stop && std::abs(s.action[2]) > kTurningYaw;
  for (int r = 0; r < (turns ? turn_repeats : 1); ++r) pool.push_back(s);
}

SampleStream::SampleStream(const TrainConfig& c, const ModelBundle& bundle, const std::vector<dataset::Episode>& episodes)
    : c_(c),
      bundle_(bundle),
      relabel_(c.augment.subgoal_fraction > 0.0),
      both_in_one_(c.step_strategy == StepStrategy::PredictBoth),
      outcome_(both_in_one_ || c.planner_outcome),
      distance_(worldmodel::codebook_distances(bundle.images->codebook(), c.distance == "squared")),
      codes_(*bundle.images),
      views_(c.data) {
  if (c.augment.perturbs()) neighbours_ = nearest_codes(distance_, c.augment.noise_neighbours);
  if (!c.augment.imagined_view_files.empty())
    imagined_ = ImaginedViews::load(c.augment.imagined_view_files, bundle.images->tokens_per_image(), bundle.images->codebook_size());
  const bool plans = c.roles != "world", worlds = c.roles != "planner" && !c.planner_only && !both_in_one_;
  auto add_planner = [&](std::vector<dataset::PlannerSample>& pool, const dataset::PlannerSample& s) {
    add_planner_sample(pool, s, c.augment.turn_repeats);
  };
  for (const auto& e : episodes) {
    if (plans)
      for (const auto& s : dataset::planner_samples(e)) {
        add_planner(plan_, s);
        if (s.current > 0 && imagined_.view(e, s.current)) add_planner(plan_imagined_, s);
      }
    if (worlds)
      for (const auto& s : dataset::world_model_samples(e)) {
        if (!trains_world_target(s)) continue;
        world_.push_back(s);
        if (s.current > 0 && imagined_.view(e, s.current)) world_imagined_.push_back(s);
      }
    if (!relabel_) continue;
    for (const auto& [a, g] : dataset::sub_segments(e)) {
      if (plans)
        for (const auto& s : dataset::planner_samples(e, a, g)) add_planner(plan_sub_, s);
      if (worlds)
        for (const auto& s : dataset::world_model_samples(e, a, g))
          if (trains_world_target(s)) world_sub_.push_back(s);
    }
  }
}

bool SampleStream::trains_world_target(const dataset::WorldModelSample& s) const {
  return c_.world_target_at_goal || s.next != s.goal;
}

TrainingSequence SampleStream::next(long k, bool world) {
  // Planner and world draws alternate within a batch: each pool counts its own draws.
  if (world) return world_sequence_at(plan_.empty() ? k : k / 2);
  return planner_sequence_at(world_.empty() ? k : k / 2);
}

// The draw-th pick over repeated epochs, each epoch a seeded permutation of its own.
std::size_t SampleStream::pick(std::size_t n, long draw, SampleSalt salt) {
  const int epoch = static_cast<int>(draw / static_cast<long>(n));
  Order& o = orders_[salt];
  if (o.n != n || o.epoch != epoch) {
    o.n = n;
    o.epoch = epoch;
    o.idx.resize(n);
    std::iota(o.idx.begin(), o.idx.end(), 0);
    std::mt19937_64 rng(c_.seed * 0x9E3779B97F4A7C15ull + static_cast<std::uint64_t>(epoch) * 7919 + static_cast<std::uint64_t>(salt));
    std::shuffle(o.idx.begin(), o.idx.end(), rng);
  }
  return o.idx[static_cast<std::size_t>(draw % static_cast<long>(n))];
}

std::mt19937_64 SampleStream::draw_rng(long draw, SampleSalt salt) const {
  return std::mt19937_64(c_.seed * 0xD1B54A32D192ED03ull + static_cast<std::uint64_t>(draw) * 0x9E3779B97F4A7C15ull +
                         static_cast<std::uint64_t>(salt));
}

bool SampleStream::from_subgoal_pool(long draw, SampleSalt salt, bool pool_empty) {
  if (!relabel_ || pool_empty) return false;
  auto rng = draw_rng(draw, salt);
  return std::uniform_real_distribution<double>(0.0, 1.0)(rng) < c_.augment.subgoal_fraction;
}

TrainingSequence SampleStream::world_sequence_at(long d) {
  // From an imagined current view to the real next one: the world model learns to catch up
  // with what its own rollout has drifted from.
  if (from_imagined_pool(d, SampleSalt::ImaginedWorldPool, world_imagined_.empty())) {
    const auto& s = world_imagined_[pick(world_imagined_.size(), d, SampleSalt::ImaginedWorldOrder)];
    return world_sequence(bundle_, codes_, s, distance_, c_.loss, {*imagined_.view(*s.episode, s.current), std::nullopt});
  }
  const bool sub = from_subgoal_pool(d, SampleSalt::WorldSubgoalPool, world_sub_.empty());
  const auto& pool = sub ? world_sub_ : world_;
  const auto& s = pool[pick(pool.size(), d, sub ? SampleSalt::WorldSubgoalOrder : SampleSalt::WorldOrder)];
  return world_sequence(bundle_, codes_, s, distance_, c_.loss, noisy_current(*s.episode, s.current, s.start, d, SampleSalt::WorldCodeNoise));
}

TrainingSequence SampleStream::planner_sequence_at(long d) {
  if (from_imagined_pool(d, SampleSalt::ImaginedPool, plan_imagined_.empty())) {
    dataset::PlannerSample s = plan_imagined_[pick(plan_imagined_.size(), d, SampleSalt::ImaginedOrder)];
    contrast_stop(s, d);
    const std::vector<int>* view = imagined_.view(*s.episode, s.current);  // none at the start (a Stop contrast's move of a one-step task)
    return planner_sequence(bundle_, codes_, s, c_.loss, false, view ? CurrentOverride{*view, std::nullopt} : CurrentOverride{});
  }
  const bool sub = from_subgoal_pool(d, SampleSalt::PlannerSubgoalPool, plan_sub_.empty());
  const auto& pool = sub ? plan_sub_ : plan_;
  dataset::PlannerSample s = pool[pick(pool.size(), d, sub ? SampleSalt::PlannerSubgoalOrder : SampleSalt::PlannerOrder)];
  contrast_stop(s, d);
  if (c_.planner_only) return planner_sequence(bundle_, codes_, s, c_.loss, true);
  std::optional<CurrentOverride> off = off_path_view(s, d);
  TrainingSequence seq = planner_sequence(bundle_, codes_, s, c_.loss, false,
                                          off ? *off : noisy_current(*s.episode, s.current, s.start, d, SampleSalt::PlannerCodeNoise));
  // Predict both (or planner_outcome): the move's target is followed by the observation it leads
  // to (an off-path view's move also ends at the next recorded pose).
  const bool onto_goal = s.current + 1 == s.goal;
  if (outcome_ && !s.stop && (both_in_one_ || c_.planner_outcome_at_goal || !onto_goal))
    append_image_target(seq, bundle_, codes_.codes(s.episode->frames.at(s.current + 1)), distance_, c_.loss);
  return seq;
}

// An imagined current view: the configured share of draws, when any task is covered (the
// direct policy sees no current view, and predict-both samples carry the real next view).
bool SampleStream::from_imagined_pool(long d, SampleSalt salt, bool pool_empty) const {
  if (pool_empty || c_.planner_only || both_in_one_) return false;
  auto rng = draw_rng(d, salt);
  return std::uniform_real_distribution<double>(0.0, 1.0)(rng) < c_.augment.imagined_views;
}

// Stop contrast: half the time the goal view itself (Stop), half the view one step before it.
void SampleStream::contrast_stop(dataset::PlannerSample& s, long d) {
  if (!(c_.augment.stop_contrast > 0.0)) return;
  auto rng = draw_rng(d, SampleSalt::StopContrast);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  if (!(u(rng) < c_.augment.stop_contrast)) return;
  s.stop = u(rng) < 0.5;
  s.current = s.stop ? s.goal : s.goal - 1;
  s.action = s.stop ? Eigen::Vector3d::Zero() : s.episode->actions[static_cast<std::size_t>(s.goal - 1)];
}

CurrentOverride SampleStream::noisy_current(const dataset::Episode& e, int current, int start, long d, SampleSalt salt) {
  CurrentOverride o;
  if (!c_.augment.perturbs() || current == start) return o;  // the start view is always real
  o.codes = codes_.codes(e.frames.at(current));
  auto rng = draw_rng(d, salt);
  perturb_codes(o.codes, neighbours_, c_.augment.current_code_noise, rng);
  return o;
}

// Pose perturbation: the current view from a pose off the recorded one, and the move from there
// to the next recorded pose as the target (Stop stays Stop: the offset is inside the success
// radius). Nothing when the draw does not perturb or the offset pose is not free.
std::optional<CurrentOverride> SampleStream::off_path_view(dataset::PlannerSample& s, long d) {
  const dataset::Episode& e = *s.episode;
  if (!(c_.augment.pose_perturbation > 0.0) || s.current == s.start || !views_.covers(e)) return std::nullopt;
  auto rng = draw_rng(d, SampleSalt::OffPathView);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  if (!(u(rng) < c_.augment.pose_perturbation)) return std::nullopt;
  const double r = c_.augment.perturb_position * std::sqrt(u(rng)), angle = 2.0 * M_PI * u(rng);
  const double turn = c_.augment.perturb_yaw * (2.0 * u(rng) - 1.0);
  const dataset::Pose2& p = e.poses[static_cast<std::size_t>(s.current)];
  const double L = e.step_length;
  const sim::CameraPose from{p.x * L, p.y * L, p.yaw};
  const sim::CameraPose to{from.x + r * std::cos(angle), from.y + r * std::sin(angle), dataset::wrap_angle(p.yaw + turn)};
  const std::optional<cv::Mat> view = views_.render(e, from, to);
  if (!view) return std::nullopt;
  CurrentOverride o{bundle_.images->encode(*view), worldmodel::PosePrompt{to.x / L, to.y / L, to.yaw}};
  if (c_.augment.perturbs()) perturb_codes(o.codes, neighbours_, c_.augment.current_code_noise, rng);
  if (c_.augment.stop_radius > 0.0) relabel_off_path(s, {to.x / L, to.y / L, to.yaw}, c_.augment.stop_radius / L);
  else if (!s.stop) s.action = dataset::relative_action({to.x / L, to.y / L, to.yaw}, e.poses[static_cast<std::size_t>(s.current) + 1]);
  return o;
}

}  // namespace uniwm::planner
