// Training-time augmentation (planner/augmentation.h): relabelling, code noise.
#include <gtest/gtest.h>

#include "../test_util.h"
#include "planner_data.h"
#include "planner/trainer.h"
#include "worldmodel/error.h"
#include "planner/augmentation.h"
#include "planner/sample_stream.h"

namespace uniwm::planner {
namespace {

// Under a stop radius an off-path view is Stop exactly when it lies within the radius of the
// goal, whichever frame it was drawn from; otherwise it moves to the next recorded pose, or to
// the goal when drawn at the goal.
TEST(Augmentation, StopRadiusLabelsOffPathViewsByDistanceToTheGoal) {
  dataset::Episode e;
  e.poses = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  e.actions = {{1, 0, 0}, {1, 0, 0}};
  dataset::PlannerSample at_goal{&e, 0, 2, 2, true, Eigen::Vector3d::Zero()};
  relabel_off_path(at_goal, {2.3, 0.1, 0.2}, 0.5);
  EXPECT_TRUE(at_goal.stop);
  relabel_off_path(at_goal, {2.0, 0.8, 0.0}, 0.5);  // drawn at the goal, rendered outside the radius
  EXPECT_FALSE(at_goal.stop);
  EXPECT_TRUE(at_goal.action.isApprox(dataset::relative_action({2.0, 0.8, 0.0}, e.poses[2])));
  EXPECT_NEAR(at_goal.action[1], -0.8, 1e-12);
  dataset::PlannerSample before{&e, 0, 2, 1, false, e.actions[1]};
  relabel_off_path(before, {1.7, 0.0, 0.0}, 0.5);  // drawn one step before, rendered inside the radius
  EXPECT_TRUE(before.stop);
  EXPECT_TRUE(before.action.isZero());
  dataset::PlannerSample mid{&e, 0, 2, 1, false, e.actions[1]};
  relabel_off_path(mid, {1.0, 0.2, 0.1}, 0.5);
  EXPECT_FALSE(mid.stop);
  EXPECT_TRUE(mid.action.isApprox(dataset::relative_action({1.0, 0.2, 0.1}, e.poses[2])));
  EXPECT_DOUBLE_EQ(Augmentation::from_json({{"stop_radius", 0.25}}, "cfg.json").stop_radius, 0.25);
  EXPECT_DOUBLE_EQ(Augmentation::from_json({{"stop_radius", 0.25}}, "cfg.json").to_json().at("stop_radius").get<double>(), 0.25);
  EXPECT_THROW_WITH(Augmentation::from_json({{"stop_radius", -0.1}}, "cfg.json"), Error, "augment.stop_radius");
}

// Turning steps' planner samples are repeated in the pools; straight moves and Stop are not.
TEST(Augmentation, TurnRepeatsPutTurningStepsIntoThePoolsMoreOften) {
  dataset::Episode e;
  e.poses = {{0, 0, 0}, {1, 0, 0}, {2, 0.1, 0.3}, {3, 0.1, 0.3}};
  e.actions = {{1, 0, 0}, {1, 0.1, 0.3}, {1, 0, -0.1}};
  std::vector<dataset::PlannerSample> pool;
  for (const auto& s : dataset::planner_samples(e)) add_planner_sample(pool, s, 3);
  ASSERT_EQ(pool.size(), 4u + 2u);  // three moves and the Stop, the turn twice more
  EXPECT_EQ(std::count_if(pool.begin(), pool.end(), [](const auto& s) { return s.current == 1; }), 3);
  EXPECT_EQ(std::count_if(pool.begin(), pool.end(), [](const auto& s) { return s.current == 2; }), 1);  // |dyaw| 0.1: straight
  std::vector<dataset::PlannerSample> natural;
  for (const auto& s : dataset::planner_samples(e)) add_planner_sample(natural, s, 1);
  EXPECT_EQ(natural.size(), 4u);
  EXPECT_EQ(Augmentation::from_json({{"turn_repeats", 4}}, "cfg.json").to_json().at("turn_repeats"), 4);
  EXPECT_EQ(Augmentation::from_json(nlohmann::json::object(), "cfg.json").turn_repeats, 1);
  EXPECT_THROW_WITH(Augmentation::from_json({{"turn_repeats", 0}}, "cfg.json"), Error, "augment.turn_repeats");
}

TEST(Augmentation, NearestCodesAndPerturbation) {
  // Four codes on a line at 0, 1, 3, 7: neighbours by distance, ties by index.
  const double at[] = {0, 1, 3, 7};
  worldmodel::RowMatrix d(4, 4);
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) d(i, j) = static_cast<float>(std::abs(at[i] - at[j]));
  const auto near = nearest_codes(d, 2);
  EXPECT_EQ(near[0], (std::vector<int>{1, 2}));
  EXPECT_EQ(near[1], (std::vector<int>{0, 2}));
  EXPECT_EQ(near[2], (std::vector<int>{1, 0}));
  EXPECT_EQ(near[3], (std::vector<int>{2, 1}));
  EXPECT_EQ(nearest_codes(d, 10)[0].size(), 3u);  // never more than the other codes
  std::mt19937_64 rng(5);
  std::vector<int> codes = {0, 1, 2, 3, 3, 2};
  auto kept = codes;
  perturb_codes(kept, near, 0.0, rng);
  EXPECT_EQ(kept, codes);
  auto moved = codes;
  perturb_codes(moved, near, 1.0, rng);
  for (std::size_t i = 0; i < codes.size(); ++i) {
    const auto& n = near[static_cast<std::size_t>(codes[i])];
    EXPECT_NE(std::find(n.begin(), n.end(), moved[i]), n.end()) << "code " << codes[i] << " became " << moved[i];
  }
  std::vector<int> bad = {9};
  EXPECT_THROW_WITH(perturb_codes(bad, near, 1.0, rng), Error, "image code 9");
  EXPECT_THROW_WITH(Augmentation::from_json({{"subgoal", 0.5}}, "cfg.json"), Error, "unknown field 'augment.subgoal'");
  EXPECT_THROW_WITH(Augmentation::from_json({{"subgoal_fraction", 1.5}}, "cfg.json"), Error, "augment.subgoal_fraction");
  EXPECT_THROW_WITH(Augmentation::from_json({{"current_code_noise", -0.1}}, "cfg.json"), Error, "augment.current_code_noise");
  EXPECT_THROW_WITH(Augmentation::from_json({{"noise_neighbours", 0}}, "cfg.json"), Error, "augment.noise_neighbours");
  EXPECT_THROW_WITH(Augmentation::from_json({{"stop_contrast", 1.1}}, "cfg.json"), Error, "augment.stop_contrast");
}

}  // namespace
}  // namespace uniwm::planner
