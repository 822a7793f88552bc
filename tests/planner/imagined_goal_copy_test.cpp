// tools/imagined_goal_copy.py: which of an open-loop run's early Stops followed an imagined copy of
// the goal's view. Real views are tokenized by the CLI with the committed tokenizer.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "../test_util.h"

namespace uniwm::planner {
namespace {

namespace fs = std::filesystem;

const std::string kTokenizer = std::string(UNIWM_SOURCE_DIR) + "/models/default/image_tokenizer.safetensors";

nlohmann::json codes_of(const fs::path& image) {
  const auto r = test::run_command(std::string(UNIWM_CLI) + " tokenizer encode --tokenizer " + kTokenizer + " " + image.string() + " 2>&1");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  nlohmann::json codes = nlohmann::json::array();
  std::stringstream in(r.out);
  for (std::string code; std::getline(in, code, ',');) codes.push_back(std::stoi(code));
  return codes;
}

nlohmann::json episode(const std::string& variant, bool stopped, const nlohmann::json& imagined) {
  nlohmann::json truth = nlohmann::json::array();
  for (int i = 0; i <= 10; ++i) truth.push_back({0.5 * i, 0.0, 0.0});
  return {{"variant", variant}, {"dataset", "office"}, {"trajectory", "t0"}, {"first_frame", 0},
          {"ground_truth", truth}, {"stopped", stopped}, {"imagined", imagined}};
}

TEST(ImaginedGoalCopy, AnEarlyStopAfterImaginingTheGoalsViewScoresOne) {
  test::TempDir dir;
  const fs::path frames = dir.path() / "office" / "t0";
  fs::create_directories(frames);
  cv::RNG rng(7);
  for (int i = 0; i <= 10; ++i) {
    cv::Mat view(64, 64, CV_8UC3);
    rng.fill(view, cv::RNG::UNIFORM, 0, 256);
    cv::imwrite((frames / (std::to_string(i) + ".png")).string(), view);
  }
  const auto goal = codes_of(frames / "10.png");
  const auto third = codes_of(frames / "3.png");
  ASSERT_EQ(goal.size(), 16u);
  const fs::path file = dir.path() / "trajectories.jsonl";
  {
    std::ofstream out(file);
    // Stopped after three imagined views, the last one the goal's: a copy.
    out << episode("uniwm/intra+cross", true, {third, third, goal, nlohmann::json::array()}).dump() << "\n";
    // Ran the full task: its last imagined view is the real one there, the goal's.
    nlohmann::json views = nlohmann::json::array();
    for (int i = 0; i < 9; ++i) views.push_back(third);
    views.push_back(goal);
    out << episode("uniwm/intra+cross", false, views).dump() << "\n";
    // Closed loop is not what the tool reads.
    out << episode("uniwm/intra+cross/closed-loop", true, {third}).dump() << "\n";
  }
  const std::string tool = std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tools/imagined_goal_copy.py --uniwm " + UNIWM_CLI +
                           " --tokenizer " + kTokenizer + " --data-root " + dir.path().string() + " ";
  const auto r = test::run_command(tool + file.string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("2 full-length open-loop episodes"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("stopped early: 1 episodes, last imagined view = goal's codes 1.000"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("imagined views 3.0"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("did not stop (sample of 1): 1 episodes, last imagined view = goal's codes 1.000, = the real view's 1.000"),
            std::string::npos) << r.out;

  // A line that is not a trajectory record is named by file and line.
  const fs::path broken = dir.path() / "broken.jsonl";
  fs::copy_file(file, broken);
  std::ofstream(broken, std::ios::app) << "{\"variant\": \"uniwm/none\"}\n";
  const auto torn = test::run_command(tool + broken.string() + " 2>&1");
  EXPECT_NE(torn.exit_code, 0);
  EXPECT_NE(torn.out.find(broken.string() + ":4: not a trajectory record"), std::string::npos) << torn.out;

  // A missing real view is named.
  fs::remove(frames / "3.png");
  const auto bad = test::run_command(tool + file.string() + " 2>&1");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.out.find((frames / "3.png").string()), std::string::npos) << bad.out;
}

}  // namespace
}  // namespace uniwm::planner
