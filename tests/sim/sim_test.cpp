#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "../test_util.h"
#include "dataset/preprocess.h"
#include "sim/generator.h"
#include "worldmodel/error.h"

namespace uniwm::sim {
namespace fs = std::filesystem;
namespace {

const Style kAll[] = {Style::Corridor, Style::Office, Style::Campus, Style::Park, Style::Offroad};

std::string all_bytes(const fs::path& dir) {
  std::vector<fs::path> files;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  std::string s;
  for (const auto& f : files) s += fs::relative(f, dir).string() + "\n" + test::read_bytes(f);
  return s;
}

TEST(Sim, SameSeedGivesIdenticalBytes) {
  test::TempDir dir;
  GenerateConfig c;
  c.style = Style::Office;
  c.trajectories = 4;
  c.trajectories_per_world = 2;
  c.seed = 5;
  generate_dataset(c, dir / "a");
  generate_dataset(c, dir / "b");
  EXPECT_EQ(all_bytes(dir / "a"), all_bytes(dir / "b"));
  c.seed = 6;
  generate_dataset(c, dir / "c");
  EXPECT_NE(all_bytes(dir / "a"), all_bytes(dir / "c"));
  EXPECT_EQ(dataset::list_trajectories(dir / "a").size(), 4u);
}

TEST(Sim, GeneratedDatasetsReadBackAndActionsIntegrateToThePoses) {
  test::TempDir dir;
  for (Style s : kAll) {
    GenerateConfig c;
    c.style = s;
    c.trajectories = 3;
    c.seed = 11;
    c.format = dataset::ImageFormat::Jpeg;
    const fs::path out = dir / style_name(s);
    generate_dataset(c, out);
    const auto meta = nlohmann::json::parse(test::read_bytes(out / "dataset.json"));
    EXPECT_EQ(meta["style"], style_name(s));
    EXPECT_EQ(meta["held_out"], s == Style::Offroad);
    const auto episodes = dataset::load_episodes(out);
    ASSERT_FALSE(episodes.empty()) << style_name(s);
    for (const auto& e : episodes) {
      EXPECT_DOUBLE_EQ(e.step_length, 0.5);
      const auto t = dataset::load_trajectory(out / e.trajectory);
      dataset::Pose2 p = e.poses[0];
      for (int k = 0; k < e.steps(); ++k) {
        p = dataset::apply_action(p, e.actions[k]);
        EXPECT_NEAR(p.x * e.step_length, t.position(e.first_frame + k + 1, 0), 1e-9);
        EXPECT_NEAR(p.y * e.step_length, t.position(e.first_frame + k + 1, 1), 1e-9);
      }
      EXPECT_EQ(t.frame(0).size(), cv::Size(64, 64));
    }
  }
  // Python's pickle + numpy read what the generator wrote.
  const auto traj = dataset::list_trajectories(dir / "park")[0];
  const auto r = test::run_command(std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tests/dataset/check_written.py " +
                                   traj.string() + " 2>&1");
  EXPECT_EQ(r.exit_code, 0) << r.out;
}

TEST(Sim, TrajectoriesNeverCrossWallsAndHaveFiveToTwentySteps) {
  for (Style s : kAll) {
    for (std::uint64_t seed = 0; seed < 4; ++seed) {
      const World w = World::generate(s, seed);
      std::mt19937_64 rng(seed);
      const TrajectoryConfig c;
      for (int k = 0; k < 10; ++k) {
        const auto poses = sample_trajectory(w, rng, c);
        ASSERT_TRUE(poses.has_value()) << style_name(s) << " seed " << seed;
        const int steps = static_cast<int>(poses->size()) - 1;
        EXPECT_GE(steps, 5);
        EXPECT_LE(steps, 20);
        for (int i = 0; i < steps; ++i) {
          const auto& a = (*poses)[i];
          const auto& b = (*poses)[i + 1];
          ASSERT_TRUE(w.segment_free(a.x, a.y, b.x, b.y, c.radius)) << style_name(s) << " step " << i;
          const double step = std::hypot(b.x - a.x, b.y - a.y);
          // The step is fixed along the path; a chord across a corner is shorter.
          EXPECT_LT(step, c.step_length + 0.15);  // plus position noise (std 0.02 per pose)
          EXPECT_GT(step, 0.5 * c.step_length);
          // Heading follows the motion: the step is mostly forward.
          const double fwd = std::cos(a.yaw) * (b.x - a.x) + std::sin(a.yaw) * (b.y - a.y);
          EXPECT_GT(fwd, 0.25) << style_name(s);
        }
      }
    }
  }
}

// Benchmark v2: driven trajectories go forward along free space, turn smoothly (never more
// than max_turn a step) and last long enough for a whole task.
TEST(Sim, DrivenTrajectoriesMoveForwardAlongFreeSpaceAndTurnSmoothly) {
  const DrivingConfig c;
  int turning = 0, steps_seen = 0;
  for (Style s : kAll) {
    for (std::uint64_t seed = 0; seed < 3; ++seed) {
      const World w = World::generate(s, seed);
      std::mt19937_64 rng(seed);
      for (int k = 0; k < 5; ++k) {
        const auto poses = drive_trajectory(w, rng, c);
        ASSERT_TRUE(poses.has_value()) << style_name(s) << " seed " << seed;
        const int steps = static_cast<int>(poses->size()) - 1;
        EXPECT_GE(steps, c.min_steps);
        EXPECT_LE(steps, c.max_steps);
        for (int i = 0; i < steps; ++i) {
          const auto& a = (*poses)[i];
          const auto& b = (*poses)[i + 1];
          ASSERT_TRUE(w.segment_free(a.x, a.y, b.x, b.y, c.radius)) << style_name(s) << " step " << i;
          EXPECT_NEAR(std::hypot(b.x - a.x, b.y - a.y), c.step_length, 0.12);
          const double fwd = std::cos(a.yaw) * (b.x - a.x) + std::sin(a.yaw) * (b.y - a.y);
          EXPECT_GT(fwd, 0.35) << style_name(s);
          const double turn = std::remainder(b.yaw - a.yaw, 2 * M_PI);
          EXPECT_LE(std::abs(turn), c.max_turn + 0.12) << style_name(s);  // plus heading noise (std 0.02 per pose)
          turning += std::abs(turn) > 0.15;
          ++steps_seen;
        }
      }
    }
  }
  // The space turns, so the robot does: not a straight-line benchmark.
  EXPECT_GT(turning, steps_seen / 10) << turning << " of " << steps_seen << " steps turn";
}

TEST(Sim, AV2DatasetSaysSoAndCutsIntoTasksOfItsLength) {
  test::TempDir dir;
  GenerateConfig c;
  c.benchmark = 2;
  c.style = Style::Office;
  c.trajectories = 3;
  c.seed = 2;
  generate_dataset(c, dir / "v2");
  const auto meta = nlohmann::json::parse(test::read_bytes(dir / "v2" / "dataset.json"));
  EXPECT_EQ(meta["benchmark"], "v2");
  EXPECT_EQ(meta["task_steps"], 10);
  for (const auto& e : dataset::load_episodes(dir / "v2")) {
    ASSERT_GE(e.steps(), 10) << e.trajectory;
    const auto tasks = dataset::tasks_of(e, 10);
    ASSERT_FALSE(tasks.empty());
    for (std::size_t i = 0; i < tasks.size(); ++i) {
      EXPECT_EQ(tasks[i].first_frame, e.first_frame + 10 * static_cast<int>(i));
      EXPECT_LE(tasks[i].steps(), 10);
      EXPECT_EQ(tasks[i].frames.front(), e.frames[10 * i]);
      EXPECT_EQ(tasks[i].poses.size(), tasks[i].frames.size());
    }
  }
  // Other worlds from --first-world on, the same worlds again for the same numbering.
  GenerateConfig later = c;
  later.first_world = 50;
  EXPECT_NE(world_for(c, 0).seed(), world_for(later, 0).seed());
  EXPECT_EQ(world_for(later, 0).seed(), world_for(c, 50 * c.trajectories_per_world).seed());
  GenerateConfig v1 = c;
  v1.benchmark = 1;
  EXPECT_NE(world_for(v1, 0).seed(), world_for(c, 0).seed());
  // Bad input: named at once.
  GenerateConfig bad = c;
  bad.benchmark = 3;
  EXPECT_THROW_WITH(generate_dataset(bad, dir / "bad"), UsageError, "v1 or v2");
  bad = c;
  bad.first_world = -1;
  EXPECT_THROW_WITH(generate_dataset(bad, dir / "bad"), UsageError, "--first-world");
  bad.first_world = kWorldsPerStyle;  // past the style's worlds
  EXPECT_THROW_WITH(generate_dataset(bad, dir / "bad"), UsageError, "runs past the 1000003 worlds");
  EXPECT_FALSE(std::filesystem::exists(dir / "bad" / "dataset.json"));
  bad = c;
  bad.task_steps = 60;
  EXPECT_THROW_WITH(generate_dataset(bad, dir / "bad"), UsageError, "task length");
}

TEST(Sim, DepthMatchesTheGeometry) {
  World w(12, 12, 1.0, Style::Corridor);
  for (int i = 0; i < 12; ++i) w.set(i, 0, 1), w.set(i, 11, 1), w.set(0, i, 1), w.set(11, i, 1);
  w.look() = Look{true, 2.5, 0.5, {0.8f, 0.8f, 0.8f}, {}, {0.5f, 0.5f, 0.5f}, 14.0, 0.6, 0.4, false};
  RenderConfig rc;
  const Renderer r(w, rc);
  cv::Mat rgb, depth;
  r.render({2.5, 6.0, 0.0}, rgb, &depth);  // facing +x: the wall cell x = 11 starts at 11 m
  EXPECT_NEAR(depth.at<float>(32, 31), 11.0 - 2.5, 1e-3);
  EXPECT_NEAR(depth.at<float>(32, 32), 11.0 - 2.5, 1e-3);
  // Floor at the bottom row: camera height * focal / (row + 0.5 - horizon), focal = 32 for 90 degrees.
  EXPECT_NEAR(depth.at<float>(63, 32), 0.5 * 32.0 / (63.5 - 32.0), 1e-4);
  // Turning left by 90 degrees faces +y, wall at y = 11.
  r.render({2.5, 6.0, M_PI / 2}, rgb, &depth);
  EXPECT_NEAR(depth.at<float>(32, 32), 11.0 - 6.0, 1e-3);
  EXPECT_THROW_WITH((Renderer(w, RenderConfig{64, 64, 200.0})), Error, "fov");
}

TEST(Sim, HeldOutStyleShowsTheEgoHoodAndOtherColours) {
  auto bottom_centre = [](Style s) {
    const World w = World::generate(s, 3);
    std::mt19937_64 rng(3);
    const auto poses = sample_trajectory(w, rng, TrajectoryConfig{});
    cv::Mat rgb;
    Renderer(w).render((*poses)[0], rgb);
    return rgb.at<cv::Vec3b>(63, 32);
  };
  const cv::Vec3b hood = bottom_centre(Style::Offroad);
  EXPECT_LT(hood[0], 60);
  EXPECT_LT(std::abs(int(hood[0]) - int(hood[2])), 12);  // grey
  for (Style s : in_domain_styles()) EXPECT_FALSE(is_held_out(s));
  EXPECT_TRUE(is_held_out(Style::Offroad));
  EXPECT_THROW_WITH(parse_style("moon"), UsageError, "unknown style 'moon'");
  EXPECT_EQ(parse_style("park"), Style::Park);
}

TEST(Sim, ClosedLoopMovesAndReportsCollisions) {
  World w(10, 10, 1.0, Style::Office);
  for (int i = 0; i < 10; ++i) w.set(i, 0, 1), w.set(i, 9, 1), w.set(0, i, 1), w.set(9, i, 1);
  Simulator sim(w, RenderConfig{}, 0.3);
  sim.reset({2.0, 5.0, 0.0});
  auto r = sim.step({1.0, 0.5, 0.3});
  EXPECT_FALSE(r.collided);
  EXPECT_NEAR(r.pose.x, 3.0, 1e-12);
  EXPECT_NEAR(r.pose.y, 5.5, 1e-12);
  EXPECT_NEAR(r.pose.yaw, 0.3, 1e-12);
  sim.reset({7.0, 5.0, 0.0});
  r = sim.step({5.0, 0.0, 0.0});  // the wall starts at x = 9
  EXPECT_TRUE(r.collided);
  EXPECT_NEAR(r.pose.x, 9.0 - 0.3, 1e-3);
  EXPECT_TRUE(w.disc_free(r.pose.x, r.pose.y, 0.3));
  cv::Mat rgb;
  sim.observe(rgb);
  EXPECT_EQ(rgb.size(), cv::Size(64, 64));
  EXPECT_THROW(sim.step({std::nan(""), 0, 0}), Error);
}

TEST(Sim, AStarFindsPathsAroundWallsAndNoneIntoEnclosures) {
  World w(12, 12, 1.0, Style::Office);
  for (int i = 0; i < 12; ++i) w.set(i, 0, 1), w.set(i, 11, 1), w.set(0, i, 1), w.set(11, i, 1);
  for (int y = 0; y < 9; ++y) w.set(6, y, 1);  // a wall with a gap at the top
  const auto path = plan_path(w, {2.5, 2.5}, {9.5, 2.5}, 0.3);
  ASSERT_TRUE(path.has_value());
  double max_y = 0;
  for (const auto& p : *path) max_y = std::max(max_y, p.y);
  EXPECT_GT(max_y, 9.0);  // went around through the gap
  const auto smooth = smooth_path(w, *path, 0.3);
  EXPECT_LT(smooth.size(), path->size());
  for (std::size_t i = 0; i + 1 < smooth.size(); ++i) EXPECT_TRUE(w.segment_free(smooth[i].x, smooth[i].y, smooth[i + 1].x, smooth[i + 1].y, 0.3));
  for (int x = 8; x <= 10; ++x) w.set(x, 4, 1);
  for (int y = 1; y <= 4; ++y) w.set(8, y, 1);  // box the goal in
  EXPECT_FALSE(plan_path(w, {2.5, 2.5}, {9.5, 2.5}, 0.3).has_value());
}

}  // namespace
}  // namespace uniwm::sim
