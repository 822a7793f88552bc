#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "../test_util.h"
#include "dataset/pickle.h"
#include "dataset/preprocess.h"
#include "dataset/trajectory.h"
#include "worldmodel/error.h"

namespace uniwm::dataset {
namespace fs = std::filesystem;
namespace {

using json = nlohmann::json;

void add_frames(const fs::path& dir, int n) {
  for (int i = 0; i < n; ++i) cv::imwrite((dir / (std::to_string(i) + ".png")).string(), cv::Mat(4, 4, CV_8UC3, cv::Scalar(i, 0, 0)));
}

// Pickles written by Python's own pickle + numpy (tests/dataset/make_pickles.py).
class PythonPickles : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    const auto r = test::run_command(std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tests/dataset/make_pickles.py " +
                                     dir_->path().string() + " 2>&1");
    ASSERT_EQ(r.exit_code, 0) << r.out;
    std::ifstream in(dir_->path() / "expected.json");
    expected_ = new json(json::parse(in));
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete expected_;
  }
  static test::TempDir* dir_;
  static json* expected_;
};
test::TempDir* PythonPickles::dir_ = nullptr;
json* PythonPickles::expected_ = nullptr;

TEST_F(PythonPickles, EveryProtocolDtypeAndLayoutLoads) {
  for (const char* name : {"f8_protocol2", "f8_protocol3", "f8_protocol4", "f8_protocol5", "f4", "i8", "fortran",
                           "yaw_column", "object_arrays", "extra_keys", "numpy2_paths"}) {
    SCOPED_TRACE(name);
    const fs::path d = dir_->path() / name;
    add_frames(d, 5);
    const Trajectory t = load_trajectory(d);
    ASSERT_EQ(t.length(), 5);
    const auto& exp = (*expected_)[name];
    for (int i = 0; i < 5; ++i) {
      EXPECT_EQ(t.position(i, 0), exp["position"][i][0].get<double>()) << i;
      EXPECT_EQ(t.position(i, 1), exp["position"][i][1].get<double>()) << i;
      EXPECT_EQ(t.yaw[i], exp["yaw"][i].get<double>()) << i;
    }
    EXPECT_EQ(t.frame_files.size(), 5u);
  }
  EXPECT_TRUE(load_trajectory(dir_->path() / "f8_protocol4").delta.has_value());
}

TEST_F(PythonPickles, BadPicklesAreErrorsNamingFileAndCause) {
  struct Case { const char* name; const char* needle; };
  for (const Case& c : {Case{"missing_yaw", "key 'yaw' is missing"}, Case{"bad_shape", "'position' has shape (10,)"},
                        Case{"not_a_dict", "expected a dict"}, Case{"evil_global", "global 'posix.system' is not allowed"}}) {
    SCOPED_TRACE(c.name);
    const fs::path d = dir_->path() / c.name;
    add_frames(d, 5);
    EXPECT_THROW_WITH(load_trajectory(d), Error, c.needle);
    EXPECT_THROW_WITH(load_trajectory(d), Error, (d / "traj_data.pkl").string());
  }
}

TEST_F(PythonPickles, TruncatedOrCorruptedBytesNeverCrash) {
  std::ifstream in(dir_->path() / "object_arrays" / "traj_data.pkl", std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto parse = [](const std::string& b) {
    return load_pickle({reinterpret_cast<const std::uint8_t*>(b.data()), b.size()}, "x.pkl");
  };
  for (std::size_t cut = 0; cut < bytes.size(); ++cut) EXPECT_THROW(parse(bytes.substr(0, cut)), Error) << cut;
  std::mt19937 rng(1);
  int errors = 0;
  for (int k = 0; k < 3000; ++k) {
    std::string b = bytes;
    for (int f = 0; f < 3; ++f) b[rng() % b.size()] = static_cast<char>(rng());
    try {
      parse(b);
    } catch (const Error& e) {
      ++errors;
      EXPECT_NE(std::string(e.what()).find("x.pkl: pickle opcode"), std::string::npos) << e.what();
    }
  }
  EXPECT_GT(errors, 100);
}

TEST(Dataset, AllRealSamplesLoadWithTheirShapes) {
  const fs::path root = UNIWM_SAMPLES_DIR;
  if (root.empty() || !fs::exists(root)) GTEST_SKIP() << "no gnm-samples";
  int count = 0;
  for (const char* ds : {"go_stanford", "recon", "sacson", "scand", "tartan_drive"}) {
    const auto trajs = list_trajectories(root / ds);
    EXPECT_EQ(trajs.size(), 15u) << ds;
    for (const auto& dir : trajs) {
      const Trajectory t = load_trajectory(dir);
      EXPECT_GE(t.length(), 9) << dir;
      EXPECT_LE(t.length(), 18) << dir;
      ASSERT_TRUE(t.delta.has_value()) << dir;
      EXPECT_EQ(t.delta->rows(), t.length() - 1) << dir;
      ++count;
    }
  }
  EXPECT_EQ(count, 75);
  // Values checked against Python's pickle + numpy.
  const Trajectory g = load_trajectory(root / "go_stanford" / "no11vc_41_0_2");
  EXPECT_EQ(g.length(), 11);
  EXPECT_DOUBLE_EQ(g.position(0, 0), 8.624203998284743);
  EXPECT_DOUBLE_EQ(g.position(0, 1), -12.507572044471912);
  EXPECT_DOUBLE_EQ(g.position(1, 0), 8.480632023254689);
  EXPECT_NEAR(g.yaw[0], -34.55245773, 1e-8);
  EXPECT_EQ(g.frame(0).size(), cv::Size(160, 120));
  const Trajectory r = load_trajectory(list_trajectories(root / "recon")[0]);
  EXPECT_EQ(r.frame(0).size(), cv::Size(640, 480));
}

TEST(Dataset, MissingFramesAndUnreadableImagesNameTheTrajectory) {
  test::TempDir dir;
  Eigen::MatrixX2d p(3, 2);
  p << 0, 0, 1, 0, 2, 0;
  Eigen::VectorXd y = Eigen::VectorXd::Zero(3);
  std::vector<cv::Mat> frames(3, cv::Mat(8, 8, CV_8UC3, cv::Scalar(1, 2, 3)));
  write_trajectory(dir / "traj_a", p, y, frames, ImageFormat::Png);
  fs::remove(dir / "traj_a" / "1.png");
  EXPECT_THROW_WITH(load_trajectory(dir / "traj_a"), Error, "trajectory traj_a: frame 1 of 3 is missing");
  write_trajectory(dir / "traj_b", p, y, frames, ImageFormat::Jpeg);
  test::write_bytes(dir / "traj_b" / "2.jpg", "not a jpeg");
  const Trajectory t = load_trajectory(dir / "traj_b");
  EXPECT_THROW_WITH(t.frame(2), Error, "trajectory traj_b: ");
  EXPECT_THROW_WITH(t.frame(2), Error, "unreadable image");
  EXPECT_THROW_WITH(load_trajectory(dir / "nowhere"), Error, "trajectory nowhere: cannot open");
  EXPECT_THROW_WITH(list_trajectories(dir / "nowhere"), Error, "not a dataset folder");
}

TEST(Dataset, WrittenTrajectoriesLoadInPythonAndBack) {
  test::TempDir dir;
  Eigen::MatrixX2d p(4, 2);
  p << 0.25, -1.5, 1.0, 2.0, 3.125, 4.0, 1e-3, 7.0;
  Eigen::VectorXd y(4);
  y << 0.1, -3.0, 3.14159, 0.0;
  std::vector<cv::Mat> frames(4, cv::Mat(16, 16, CV_8UC3, cv::Scalar(10, 20, 30)));
  write_trajectory(dir / "t", p, y, frames);
  const auto r = test::run_command(std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tests/dataset/check_written.py " +
                                   (dir / "t").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const json j = json::parse(r.out);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(j["position"][i][0].get<double>(), p(i, 0));
    EXPECT_EQ(j["position"][i][1].get<double>(), p(i, 1));
    EXPECT_EQ(j["yaw"][i].get<double>(), y[i]);
  }
  EXPECT_EQ(j["delta"].size(), 3u);
  const Trajectory back = load_trajectory(dir / "t");
  EXPECT_EQ(back.position, p);
  EXPECT_EQ(back.yaw, y);
  EXPECT_EQ(back.frame(3).size(), cv::Size(16, 16));
}

TEST(Preprocess, ActionsAreInTheRobotFrameAndWrap) {
  EXPECT_NEAR(wrap_angle(3 * std::numbers::pi), std::numbers::pi, 1e-12);
  EXPECT_NEAR(wrap_angle(-std::numbers::pi), std::numbers::pi, 1e-12);
  EXPECT_NEAR(wrap_angle(-34.55245773), -34.55245773 + 10 * std::numbers::pi, 1e-9);
  // Facing +y (yaw 90 deg), moving +y is forward, moving -x is to the left.
  const Pose2 from{1, 1, std::numbers::pi / 2};
  const auto a = relative_action(from, {1, 2, std::numbers::pi / 2});
  EXPECT_NEAR(a[0], 1, 1e-12);
  EXPECT_NEAR(a[1], 0, 1e-12);
  const auto b = relative_action(from, {0, 1, std::numbers::pi});
  EXPECT_NEAR(b[0], 0, 1e-12);
  EXPECT_NEAR(b[1], 1, 1e-12);
  EXPECT_NEAR(b[2], std::numbers::pi / 2, 1e-12);
  // Crossing +-pi gives the short way round.
  EXPECT_NEAR(relative_action({0, 0, 3.1}, {0, 0, -3.1})[2], 2 * std::numbers::pi - 6.2, 1e-12);
}

TEST(Preprocess, IntegratingNormalisedActionsReproducesThePoses) {
  const fs::path root = UNIWM_SAMPLES_DIR;
  if (root.empty() || !fs::exists(root)) GTEST_SKIP() << "no gnm-samples";
  int episodes = 0;
  for (const char* ds : {"go_stanford", "recon", "sacson", "scand", "tartan_drive"}) {
    for (const Episode& e : load_episodes(root / ds)) {
      EXPECT_DOUBLE_EQ(e.step_length, published_step_length(ds));
      Pose2 p = e.poses[0];
      for (int t = 0; t < e.steps(); ++t) {
        EXPECT_GE(e.actions[t][0], 0.0);  // backward motions were filtered
        p = apply_action(p, e.actions[t]);
        const Pose2& q = e.poses[t + 1];
        EXPECT_NEAR(p.x * e.step_length, q.x * e.step_length, 1e-9) << e.trajectory << " step " << t;
        EXPECT_NEAR(p.y * e.step_length, q.y * e.step_length, 1e-9);
        EXPECT_NEAR(wrap_angle(p.yaw - q.yaw), 0.0, 1e-9);
      }
      EXPECT_GE(e.steps(), 3);
      ++episodes;
    }
  }
  EXPECT_GT(episodes, 60);
}

TEST(Preprocess, BackwardStepsSplitAndShortStretchesDrop) {
  Trajectory t;
  t.name = "synthetic";
  const std::vector<double> xs = {0, 1, 2, 3, 4, 3.5, 4.5, 5.5, 6.5, 7.5, 8.5, 8.0, 9.0};
  t.position.resize(static_cast<Eigen::Index>(xs.size()), 2);
  t.yaw = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(xs.size()));
  for (std::size_t i = 0; i < xs.size(); ++i) {
    t.position(static_cast<Eigen::Index>(i), 0) = xs[i];
    t.position(static_cast<Eigen::Index>(i), 1) = 0;
    t.frame_files.push_back(std::to_string(i) + ".jpg");
  }
  const auto eps = preprocess(t, "x", 0.5);
  ASSERT_EQ(eps.size(), 2u);  // [0..4] (4 steps), [5..10] (5 steps); [11..12] is too short
  EXPECT_EQ(eps[0].steps(), 4);
  EXPECT_EQ(eps[1].first_frame, 5);
  EXPECT_EQ(eps[1].steps(), 5);
  EXPECT_NEAR(eps[1].actions[0][0], 2.0, 1e-12);  // 1 m / 0.5 m per unit
  EXPECT_EQ(eps[1].frames[0], "5.jpg");
  const auto planner = planner_samples(eps[0]);
  ASSERT_EQ(planner.size(), 5u);
  EXPECT_TRUE(planner.back().stop);
  EXPECT_FALSE(planner[0].stop);
  EXPECT_EQ(planner[2].goal, 4);
  const auto world = world_model_samples(eps[0]);
  ASSERT_EQ(world.size(), 4u);
  EXPECT_EQ(world[3].next, 4);
}

TEST(Preprocess, SubSegmentSamplesRelabelTheGoal) {
  Trajectory t;
  t.name = "seg";
  t.position = Eigen::MatrixXd::Zero(5, 2);
  t.yaw = Eigen::VectorXd::Zero(5);
  for (int i = 0; i < 5; ++i) {
    t.position(i, 0) = 0.5 * i;
    t.frame_files.push_back(std::to_string(i) + ".jpg");
  }
  const auto eps = preprocess(t, "x", 0.5);
  ASSERT_EQ(eps.size(), 1u);
  const auto segments = sub_segments(eps[0]);
  ASSERT_EQ(segments.size(), 9u);  // 4 * 5 / 2 pairs, less the whole episode (0, 4)
  EXPECT_EQ(segments.front(), std::make_pair(0, 1));
  EXPECT_EQ(segments.back(), std::make_pair(3, 4));
  EXPECT_EQ(std::count(segments.begin(), segments.end(), std::make_pair(0, 4)), 0);
  const auto planner = planner_samples(eps[0], 1, 3);
  ASSERT_EQ(planner.size(), 3u);
  for (const auto& s : planner) {
    EXPECT_EQ(s.start, 1);
    EXPECT_EQ(s.goal, 3);
  }
  EXPECT_EQ(planner[0].current, 1);
  EXPECT_FALSE(planner[1].stop);
  EXPECT_NEAR(planner[1].action[0], 1.0, 1e-12);
  EXPECT_TRUE(planner[2].stop);
  const auto world = world_model_samples(eps[0], 2, 4);
  ASSERT_EQ(world.size(), 2u);
  EXPECT_EQ(world[0].start, 2);
  EXPECT_EQ(world[1].next, 4);
  try {
    planner_samples(eps[0], 3, 5);
    FAIL() << "a segment past the last pose was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("seg"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("3..5"), std::string::npos) << e.what();
  }
  EXPECT_THROW(world_model_samples(eps[0], 2, 2), Error);
}

TEST(Preprocess, SplitIsSeededAndStable) {
  int test = 0;
  for (int i = 0; i < 2000; ++i) {
    const std::string name = "traj_" + std::to_string(i);
    EXPECT_EQ(in_test_split(name, 0.2, 7), in_test_split(name, 0.2, 7));
    test += in_test_split(name, 0.2, 7);
  }
  EXPECT_NEAR(test / 2000.0, 0.2, 0.03);
  int differ = 0;
  for (int i = 0; i < 200; ++i) differ += in_test_split("t" + std::to_string(i), 0.5, 1) != in_test_split("t" + std::to_string(i), 0.5, 2);
  EXPECT_GT(differ, 50);
}

}  // namespace
}  // namespace uniwm::dataset
