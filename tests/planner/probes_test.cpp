// The model diagnostics (uniwm diagnose stop|actions|tokens) on a tiny trained model.
#include <gtest/gtest.h>

#include "../test_util.h"
#include "planner_data.h"
#include "planner/trainer.h"
#include "worldmodel/error.h"
#include "planner/action_probe.h"
#include "planner/stop_probe.h"
#include "planner/token_probe.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::planner {
namespace {

TEST_F(TrainerTest, StopProbeReportsProbabilitiesPerViewKind) {
  train(TrainConfig::from_json(config("probe", 1), "probe"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "probe");
  ProbeConfig c = probe_config();
  const StopProbe p = probe_stop(m, c);
  EXPECT_EQ(p.tasks, 3);
  EXPECT_GT(p.near_goal_views, 0);
  for (double v : {p.at_goal, p.before_goal, p.mid_path, p.near_goal}) {
    EXPECT_GT(v, 0.0);
    EXPECT_LT(v, 1.0);
  }
  EXPECT_TRUE(p.to_json().contains("p_stop_one_step_before"));
  c.training_split = true;  // ... so the training split is empty
  EXPECT_THROW_WITH(probe_stop(m, c), Error, "no usable trajectory");
}

// The action probe decodes one move per recorded step and sets it against two blind
// predictors; its counts add up and every error is a mean absolute difference.
TEST_F(TrainerTest, ActionProbeComparesWithBlindPredictors) {
  train(TrainConfig::from_json(config("aprobe", 1), "aprobe"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "aprobe");
  ProbeConfig c = probe_config();
  const auto eps = probe_tasks(c, "test");
  int recorded = 0, turns = 0;
  for (const auto& e : eps) {
    recorded += e.steps();
    for (const auto& a : e.actions) turns += std::abs(a[2]) > 0.15;
  }
  for (bool direct : {false, true}) {
    const ActionProbe p = probe_actions(m, c, direct);
    EXPECT_EQ(p.tasks, 3);
    EXPECT_EQ(p.steps, recorded);
    EXPECT_LE(p.false_stops, p.steps);
    if (p.false_stops == 0) {
      EXPECT_EQ(p.turn_steps, turns);
    }
    for (int d = 0; d < 3; ++d) {
      EXPECT_GE(p.error[d], 0.0);
      EXPECT_GE(p.straight_error[d], 0.0);
      EXPECT_LE(p.median_error[d], p.straight_error[d] + 1e-9) << "the median is the best constant for absolute error, dim " << d;
    }
    EXPECT_EQ(p.to_json().at("steps"), recorded);
    int straight = 0;
    for (const auto& e : eps)
      for (const auto& a : e.actions) straight += std::abs(a[2]) < 0.05;
    if (p.false_stops == 0) {
      EXPECT_EQ(p.straight_steps, straight);
    }
    EXPECT_LE(p.straight_steps, straight);
    EXPECT_GE(p.false_turns, 0);
    EXPECT_LE(p.false_turns, p.straight_steps);
    EXPECT_LE(p.wrong_way_turns + p.turn_sign_agrees, p.turn_steps);
    // The yaw distribution is read at every recorded turn, false stops included; the lateral
    // one at the turns whose recorded dy leaves its margin.
    int lateral_turns = 0;
    for (const auto& e : eps)
      for (const auto& a : e.actions) lateral_turns += std::abs(a[2]) > 0.15 && std::abs(a[1]) > 0.02;
    EXPECT_EQ(p.yaw_mass.steps, turns);
    EXPECT_EQ(p.lateral_mass.steps, lateral_turns);
    for (const SideMass* s : {&p.yaw_mass, &p.lateral_mass}) {
      EXPECT_GE(s->agrees, 0);
      EXPECT_LE(s->agrees, s->steps);
      if (s->steps == 0) continue;
      EXPECT_GT(s->same, 0.0);
      EXPECT_GT(s->other, 0.0);
      EXPECT_LE((s->same + s->other) / s->steps, 1.0 + 1e-9);
    }
    EXPECT_GT(p.yaw_mass.steps, 0);
    EXPECT_EQ(p.to_json().at("lateral_mass").at("steps"), p.lateral_mass.steps);
  }
  c.training_split = true;
  EXPECT_THROW_WITH(probe_actions(m, c), Error, "action probe: no usable trajectory");
}

// The token probe compares each probe view with the goal view by codes and by pixels. Rendering
// the goal pose anew reproduces the stored frame (the control), the view one step before is its
// own reference, and its pixel distance matches a direct computation.
TEST_F(TrainerTest, TokenProbeMeasuresViewsAgainstTheGoal) {
  train(TrainConfig::from_json(config("tprobe", 1), "tprobe"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "tprobe");
  ProbeConfig c = probe_config();
  const TokenProbe p = probe_tokens(*m.images, c);
  EXPECT_EQ(p.tasks, 3);
  EXPECT_EQ(p.codes_per_view, m.images->tokens_per_image());
  EXPECT_EQ(p.rendered_goal.views, 3);
  EXPECT_DOUBLE_EQ(p.rendered_goal.codes, 0.0);
  EXPECT_DOUBLE_EQ(p.rendered_goal.pixels, 0.0);
  EXPECT_DOUBLE_EQ(p.before.codes_closer, 0.5);
  EXPECT_GT(p.mid.pixels, 0.0);
  for (const ViewDistance* d : {&p.before, &p.mid, &p.near, &p.shifted, &p.turned}) {
    EXPECT_GE(d->codes, 0.0);
    EXPECT_LE(d->codes, p.codes_per_view);
    EXPECT_GE(d->codes_closer, 0.0);
    EXPECT_LE(d->codes_closer, 1.0);
  }
  double before_rmse = 0;
  for (const auto& e : probe_tasks(c, "test")) {
    cv::Mat goal, before;
    m.images->preprocess(worldmodel::read_image(e.frames.back())).convertTo(goal, CV_64F);
    m.images->preprocess(worldmodel::read_image(e.frames[e.frames.size() - 2])).convertTo(before, CV_64F);
    cv::Mat d = goal - before;
    before_rmse += std::sqrt(d.dot(d) / static_cast<double>(d.total() * d.channels())) / 3.0;
  }
  EXPECT_NEAR(p.before.pixels, before_rmse, 1e-9);
  EXPECT_EQ(p.to_json().at("near_goal_turn_only").at("views"), p.turned.views);
  c.training_split = true;
  EXPECT_THROW_WITH(probe_tokens(*m.images, c), Error, "token probe: no usable trajectory");
}

TEST(TokenProbe, CodesChangedCountsDifferingPositions) {
  EXPECT_EQ(codes_changed(std::vector<int>{1, 2, 3, 4}, std::vector<int>{1, 5, 3, 0}), 2);
  EXPECT_EQ(codes_changed(std::vector<int>{}, std::vector<int>{}), 0);
  EXPECT_THROW_WITH(codes_changed(std::vector<int>{1, 2}, std::vector<int>{1}), Error, "2 and 1 image codes");
}

}  // namespace
}  // namespace uniwm::planner
