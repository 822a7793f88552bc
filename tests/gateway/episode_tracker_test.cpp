#include "gateway/episode_tracker.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "../test_util.h"
#include "gateway/navigation_request.h"
#include "worldmodel/error.h"

namespace uniwm::gateway {
namespace {

TEST(EpisodeTracker, StepsFeedTheEpisodeAndItsEndWritesTheTreeAndForgetsIt) {
  test::TempDir dir;
  EpisodeTracker t(dir.path(), 0.25);
  EXPECT_FALSE(t.step(7, 0, 1, 0, false)) << "an episode that never started";
  t.start(7, 0, 0);
  const auto d = t.step(7, 0, 1.0, 0, false);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->name, "uniwm-gateway/visited_space/7");
  EXPECT_EQ(d->message, "step 0");
  EXPECT_EQ(d->stats.poses, 2);
  EXPECT_NEAR(d->stats.path_length_m, 1.0, 1e-9);
  EXPECT_FALSE(t.step(7, 1, 2.0, 0, true)) << "a Stop does not move";
  t.step(7, 2, 0.0, 0, false);
  const auto back = t.step(7, 3, 0.05, 0, false);
  EXPECT_GE(back->stats.revisits, 1);
  EXPECT_EQ(back->values().size(), 5u);
  EXPECT_EQ(back->values()[0], (std::pair<std::string, std::string>{"poses", "4"}));
  test::expect_error_containing([&] { t.step(7, 4, std::numeric_limits<double>::quiet_NaN(), 0, false); }, {"episode 7", "step 4", "not finite"});
  EXPECT_EQ(t.step(7, 5, 0.1, 0, false)->stats.poses, 5) << "the bad record left the episode as it was";
  const auto end = t.end(7);
  ASSERT_TRUE(end);
  EXPECT_NE(end->message.find("7.bt"), std::string::npos);
  EXPECT_TRUE(std::filesystem::exists(dir / "7.bt"));
  EXPECT_EQ(t.running(), 0u);
  EXPECT_FALSE(t.end(7));
}

TEST(EpisodeTracker, ARepeatedStartBeginsTheEpisodeAfresh) {
  test::TempDir dir;
  EpisodeTracker t(dir.path(), 0.25);
  t.start(1, 0, 0);
  t.step(1, 0, 3, 0, false);
  t.start(1, 5, 5);
  EXPECT_EQ(t.step(1, 0, 5.5, 5, false)->stats.poses, 2);
  t.start(2, 0, 0);
  EXPECT_EQ(t.running(), 2u);
}

NavigationRequestFields good() {
  NavigationRequestFields r;
  r.start = r.goal = {4, 3, "bgr8", 36, 12};
  r.step_length = 0.5;
  r.max_steps = 10;
  return r;
}

TEST(NavigationRequest, EveryFieldAtFaultIsNamed) {
  check_navigation_request(good());
  auto expect = [](NavigationRequestFields r, std::initializer_list<std::string> parts) {
    test::expect_error_containing([&] { check_navigation_request(r); }, parts);
  };
  auto r = good();
  r.step_length = -1;
  expect(r, {"'step_length'", "positive"});
  r = good();
  r.step_length = std::numeric_limits<double>::infinity();
  expect(r, {"'step_length'"});
  r = good();
  r.max_steps = 0;
  expect(r, {"'max_steps'", "[1, 1000]"});
  r = good();
  r.memory = "everything";
  expect(r, {"'memory'", "everything"});
  r = good();
  r.yaw = std::nan("");
  expect(r, {"'start_pose'"});
  r = good();
  r.start.width = 0;
  expect(r, {"'start'", "empty"});
  r = good();
  r.goal.encoding = "32FC1";
  expect(r, {"'goal'", "32FC1"});
  r = good();
  r.goal.bytes = 35;
  expect(r, {"'goal'", "35 bytes"});
  r = good();
  r.start.step = 11;
  expect(r, {"'start'", "row step"});
}

}  // namespace
}  // namespace uniwm::gateway
