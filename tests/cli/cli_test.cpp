// Drives the `uniwm` executable as scripts and later issues do: the command forms, stdout
// formats and exit codes (0 ok, 1 runtime error, 2 usage error) with one-line messages.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "../test_util.h"
#include <nlohmann/json.hpp>

#include "worldmodel/safetensors.h"

namespace uniwm {
namespace {

using test::run_command;

std::string cli() { return UNIWM_CLI; }

// Runs the CLI; stderr is captured into `err`.
test::CommandResult run_cli(const std::string& args, const test::TempDir& dir, std::string* err = nullptr) {
  const auto err_path = dir / "stderr.txt";
  auto r = run_command(cli() + " " + args + " 2>" + err_path.string());
  if (err) *err = test::read_bytes(err_path);
  return r;
}

void make_images(const std::filesystem::path& folder, int count) {
  std::filesystem::create_directories(folder);
  for (int i = 0; i < count; ++i) {
    cv::Mat m(48, 64, CV_8UC3);
    cv::randu(m, cv::Scalar::all(0), cv::Scalar::all(255));
    cv::GaussianBlur(m, m, cv::Size(9, 9), 3.0);
    cv::imwrite((folder / (std::to_string(i) + ".png")).string(), m);
  }
}

TEST(Cli, VersionAndHelp) {
  test::TempDir dir;
  auto r = run_cli("--version", dir);
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.out.rfind("uniwm ", 0), 0u) << r.out;
  r = run_cli("--help", dir);
  EXPECT_EQ(r.exit_code, 0);
  for (const char* sub : {"tokenizer", "text", "inspect"}) EXPECT_NE(r.out.find(sub), std::string::npos) << sub;
}

TEST(Cli, UsageErrorsExitWithTwo) {
  test::TempDir dir;
  std::string err;
  EXPECT_EQ(run_cli("", dir, &err).exit_code, 2);
  EXPECT_NE(err.find("usage error"), std::string::npos) << err;
  EXPECT_EQ(run_cli("tokenizer train --out x.safetensors", dir, &err).exit_code, 2);
  EXPECT_NE(err.find("--images"), std::string::npos) << err;
  EXPECT_EQ(run_cli("text train --corpus /no/such/file --out t.json", dir, &err).exit_code, 2);
  EXPECT_EQ(run_cli("nosuchcommand", dir, &err).exit_code, 2);
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
}

TEST(Cli, ImageTokenizerTrainEncodeDecodeInspect) {
  test::TempDir dir;
  make_images(dir / "images" / "traj0", 12);
  const auto tok = (dir / "tok.safetensors").string();
  std::string err;
  auto r = run_cli("tokenizer train --images " + (dir / "images").string() + " --out " + tok + " --codes 64 --seed 3", dir, &err);
  ASSERT_EQ(r.exit_code, 0) << err;
  r = run_cli("tokenizer encode --tokenizer " + tok + " " + (dir / "images" / "traj0" / "3.png").string(), dir, &err);
  ASSERT_EQ(r.exit_code, 0) << err;
  int commas = 0;
  for (char c : r.out) commas += c == ',';
  EXPECT_EQ(commas, 63);
  test::write_bytes(dir / "ids.txt", r.out);
  const auto png = (dir / "rec.png").string();
  r = run_command(cli() + " tokenizer decode --tokenizer " + tok + " --out " + png + " < " + (dir / "ids.txt").string());
  ASSERT_EQ(r.exit_code, 0);
  const cv::Mat rec = cv::imread(png);
  EXPECT_EQ(rec.size(), cv::Size(64, 64));
  r = run_cli("inspect " + tok, dir, &err);
  ASSERT_EQ(r.exit_code, 0) << err;
  EXPECT_NE(r.out.find("codebook\tF32\t[64, 192]"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("uniwm.tokenizer = patch_vq"), std::string::npos) << r.out;
  r = run_cli("tokenizer eval --tokenizer " + tok + " --images " + (dir / "images").string(), dir, &err);
  ASSERT_EQ(r.exit_code, 0) << err;
  EXPECT_NE(r.out.find("\"psnr_mean\""), std::string::npos) << r.out;
}

TEST(Cli, RuntimeErrorsExitWithOneAndNameTheCulprit) {
  test::TempDir dir;
  std::string err;
  test::write_bytes(dir / "bad.safetensors", "garbage!");
  EXPECT_EQ(run_cli("inspect " + (dir / "bad.safetensors").string(), dir, &err).exit_code, 1);
  EXPECT_NE(err.find("bad.safetensors"), std::string::npos) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  make_images(dir / "im", 2);
  EXPECT_EQ(run_cli("tokenizer train --images " + (dir / "im").string() + " --out t.safetensors", dir, &err).exit_code, 1);
  EXPECT_NE(err.find("fewer than the codebook size"), std::string::npos) << err;
  EXPECT_EQ(run_cli("tokenizer train --images " + (dir / "im").string() + " --out " + (dir / "t.safetensors").string() +
                        " --codes 8",
                    dir, &err).exit_code, 0) << err;
  // Unknown code and non-numeric id on stdin.
  auto r = run_command("echo 1,2,99999 | " + cli() + " tokenizer decode --tokenizer " + (dir / "t.safetensors").string() +
                       " --out " + (dir / "o.png").string() + " 2>" + (dir / "e.txt").string());
  EXPECT_EQ(r.exit_code, 1);
  r = run_command("echo 1,x,3 | " + cli() + " tokenizer decode --tokenizer " + (dir / "t.safetensors").string() +
                  " --out " + (dir / "o.png").string() + " 2>" + (dir / "e.txt").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(test::read_bytes(dir / "e.txt").find("'x'"), std::string::npos);
  test::write_bytes(dir / "grey.png", "");
  cv::imwrite((dir / "grey.png").string(), cv::Mat(8, 8, CV_8UC1, cv::Scalar(1)));
  EXPECT_EQ(run_cli("tokenizer encode --tokenizer " + (dir / "t.safetensors").string() + " " + (dir / "grey.png").string(), dir, &err).exit_code, 1);
  EXPECT_NE(err.find("channels"), std::string::npos) << err;
}

TEST(Cli, TextTrainEncodeDecodeRoundTrip) {
  test::TempDir dir;
  std::string text;
  for (int i = 0; i < 200; ++i) text += "the robot moves to the goal " + std::to_string(i % 13) + "\n";
  test::write_bytes(dir / "corpus.txt", text);
  const auto tj = (dir / "tokenizer.json").string();
  std::string err;
  ASSERT_EQ(run_cli("text train --corpus " + (dir / "corpus.txt").string() + " --vocab-size 300 --out " + tj, dir, &err).exit_code, 0) << err;
  const std::string sample = std::string("the robot \xff\xfe bytes\n", 21);
  test::write_bytes(dir / "in.txt", sample);
  auto r = run_command(cli() + " text encode --tokenizer " + tj + " < " + (dir / "in.txt").string());
  ASSERT_EQ(r.exit_code, 0);
  test::write_bytes(dir / "ids.txt", r.out);
  r = run_command(cli() + " text decode --tokenizer " + tj + " < " + (dir / "ids.txt").string());
  ASSERT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.out, sample);
  r = run_command("echo 5,123456 | " + cli() + " text decode --tokenizer " + tj + " 2>" + (dir / "e.txt").string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(test::read_bytes(dir / "e.txt").find("123456"), std::string::npos);
  test::write_bytes(dir / "broken.json", "{");
  EXPECT_EQ(run_cli("text encode --tokenizer " + (dir / "broken.json").string() + " < /dev/null", dir, &err).exit_code, 1);
  EXPECT_NE(err.find("broken.json"), std::string::npos) << err;
}

TEST(Cli, SimGenerateThenDatasetStatsAndShow) {
  test::TempDir dir;
  std::string err;
  const auto out = (dir / "park").string();
  ASSERT_EQ(run_cli("sim generate --style park --trajectories 3 --seed 3 --out " + out, dir, &err).exit_code, 0) << err;
  auto r = run_cli("dataset stats " + out, dir, &err);
  ASSERT_EQ(r.exit_code, 0) << err;
  const auto stats = nlohmann::json::parse(r.out);
  EXPECT_EQ(stats["trajectories"], 3);
  EXPECT_EQ(stats["image_sizes"]["64x64"], 3);
  const std::string traj = out + "/park_s3_00001";
  r = run_cli("dataset show " + traj + " --json", dir, &err);
  ASSERT_EQ(r.exit_code, 0) << err;
  const auto show = nlohmann::json::parse(r.out);
  EXPECT_EQ(show["frames"].get<int>(), static_cast<int>(show["yaw"].size()));
  EXPECT_EQ(show["position"][0].size(), 2u);
  EXPECT_EQ(run_cli("sim generate --style moon --trajectories 1 --out " + out, dir, &err).exit_code, 2);
  EXPECT_NE(err.find("unknown style 'moon'"), std::string::npos) << err;
  EXPECT_EQ(run_cli("dataset show " + (dir / "none").string() + " --json", dir, &err).exit_code, 1);
  EXPECT_NE(err.find("trajectory none"), std::string::npos) << err;
  EXPECT_EQ(run_cli("dataset stats " + dir.path().string(), dir, &err).exit_code, 1);
  EXPECT_NE(err.find("no trajectory"), std::string::npos) << err;
  ASSERT_EQ(run_cli("sim contact-sheet --size 32 --out " + (dir / "sheet.png").string(), dir, &err).exit_code, 0) << err;
  EXPECT_EQ(cv::imread((dir / "sheet.png").string()).rows, 5 * 32);
}

// A background run's log is read with tail and grep: into a file, each step is a line.
TEST(Cli, TrainLogsOneLinePerStepIntoAFile) {
  test::TempDir dir;
  std::string err;
  const auto data = (dir / "park").string();
  ASSERT_EQ(run_cli("sim generate --style park --trajectories 3 --seed 3 --out " + data, dir, &err).exit_code, 0) << err;
  const nlohmann::json config = {
      {"data", {data}},
      {"out", (dir / "model").string()},
      {"tokenizer", {{"codebook_size", 16}, {"kmeans_iterations", 2}}},
      {"model", {{"hidden_size", 32}, {"intermediate_size", 48}, {"num_hidden_layers", 1}, {"num_attention_heads", 2}}},
      {"steps", 3},
      {"batch", 2},
      {"seed", 5},
      {"threads", 1}};
  test::write_bytes(dir / "train.json", config.dump());
  ASSERT_EQ(run_cli("train --config " + (dir / "train.json").string(), dir, &err).exit_code, 0) << err;
  EXPECT_EQ(err.find('\r'), std::string::npos) << err;
  std::vector<std::string> steps;
  std::istringstream lines(err);
  for (std::string line; std::getline(lines, line);)
    if (line.rfind("step ", 0) == 0) steps.push_back(line.substr(0, line.find(' ', 5)));
  EXPECT_EQ(steps, (std::vector<std::string>{"step 1/3", "step 2/3", "step 3/3"})) << err;
  EXPECT_NE(err.find("wrote " + (dir / "model").string() + " (step 3)\n"), std::string::npos) << err;
}

}  // namespace
}  // namespace uniwm
