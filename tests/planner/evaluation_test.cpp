// The evaluation (planner/evaluation.h): its report from typed episode records, and whole runs
// of the fixture model.
#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "../test_util.h"
#include "planner/eval_report.h"
#include <opencv2/imgproc.hpp>
#include "planner/sim_views.h"
#include "planner/episode_map.h"
#include "rollout_fixture.h"
#include "worldmodel/error.h"

namespace uniwm::planner {
namespace {

EpisodeRecord record(bool success, double ate, int steps, double seconds) {
  EpisodeRecord r;
  r.success = success;
  r.ate = ate;
  r.rpe.translation = ate / 2;
  r.final_distance = ate * 2;
  r.collisions = 1;
  for (int i = 0; i < steps; ++i) r.steps.push_back(RolloutStep{false, {1, 0, 0}, {}, {}, seconds});
  r.ground_truth = {{0, 0, 0}, {1, 0, 0}};
  r.predicted = {{0, 0, 0}, {1, 0.5, 0}};
  return r;
}

TEST(EvalReport, VariantMetricsAreMeansOverEpisodesAndPoolingWeighsByEpisode) {
  const auto m = variant_metrics({record(true, 1.0, 2, 0.5), record(false, 3.0, 4, 0.25)}, true);
  EXPECT_EQ(m["episodes"], 2);
  EXPECT_DOUBLE_EQ(m["sr"].get<double>(), 0.5);
  EXPECT_DOUBLE_EQ(m["ate"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(m["final_distance"].get<double>(), 4.0);
  EXPECT_DOUBLE_EQ(m["seconds_per_step"].get<double>(), 2.0 / 6.0);
  EXPECT_DOUBLE_EQ(m["seconds_per_trajectory"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(m["collisions_per_episode"].get<double>(), 1.0);
  EXPECT_FALSE(variant_metrics({record(true, 1, 1, 1)}, false).contains("collisions_per_episode"));
  nlohmann::json all;
  all["a"]["v"] = variant_metrics({record(true, 1.0, 1, 1)}, false);
  all["b"]["v"] = variant_metrics({record(false, 4.0, 1, 1), record(false, 4.0, 1, 1), record(false, 1.0, 1, 1)}, false);
  all["b"]["imagination"] = {{"frames", 3}};
  const auto pooled = pooled_metrics(all);
  EXPECT_EQ(pooled["v"]["episodes"], 4);
  EXPECT_DOUBLE_EQ(pooled["v"]["sr"].get<double>(), 0.25);
  EXPECT_DOUBLE_EQ(pooled["v"]["ate"].get<double>(), 2.5);
  EXPECT_FALSE(pooled.contains("imagination"));
  all["b"].erase("imagination");
  const std::string table = markdown_table(all, false);
  EXPECT_NE(table.find("| b | v | 3 | 0.000 [0.000, 0.000] |"), std::string::npos) << table;
  EXPECT_EQ(overlay_file_name("office", "uniwm/intra+cross"), "trajectories_office_uniwm_intra_cross.png");
}

// SR differences of 0.1 must be told from noise: the interval of the mean over episodes.
TEST(EvalReport, BootstrapIntervalsContainTheMeanAndNarrowWithMoreEpisodes) {
  EXPECT_EQ(bootstrap_ci95({}), (std::array<double, 2>{0, 0}));
  EXPECT_EQ(bootstrap_ci95({1, 1, 1}), (std::array<double, 2>{1, 1}));
  std::vector<double> few, many;
  for (int i = 0; i < 20; ++i) few.push_back(i % 2);
  for (int i = 0; i < 400; ++i) many.push_back(i % 2);
  const auto a = bootstrap_ci95(few), b = bootstrap_ci95(many);
  EXPECT_LT(a[0], 0.5);
  EXPECT_GT(a[1], 0.5);
  EXPECT_LT(b[1] - b[0], (a[1] - a[0]) / 3);  // 20 times the episodes, a fifth of the width
  EXPECT_NEAR(b[1] - b[0], 2 * 1.96 * 0.5 / 20, 0.02);  // the normal approximation's width
  EXPECT_EQ(bootstrap_ci95(few, 7), bootstrap_ci95(few, 7));
  const auto m = variant_metrics({record(true, 1.0, 1, 1), record(false, 3.0, 1, 1)}, false);
  ASSERT_TRUE(m.contains("sr_ci95"));
  EXPECT_LE(m["sr_ci95"][0].get<double>(), 0.5);
  EXPECT_GE(m["sr_ci95"][1].get<double>(), 0.5);
}

TEST(EvalReport, AnEpisodeRecordWritesTheTrajectoriesLine) {
  EpisodeRecord r = record(true, 1.5, 1, 0.1);
  r.dataset = "office";
  r.trajectory = "traj_3";
  r.variant = "uniwm/none";
  r.episode = 42;
  r.step_length = 0.5;
  r.steps.push_back(RolloutStep{true});
  r.stopped = true;
  const auto j = r.to_json();
  EXPECT_EQ(j["actions"][0], (nlohmann::json{0.5, 0.0, 0.0})) << "metres";
  EXPECT_EQ(j["actions"][1], "Stop");
  EXPECT_EQ(j["predicted"][1], (nlohmann::json{1.0, 0.5, 0.0}));
  for (const char* k : {"dataset", "trajectory", "variant", "episode", "success", "ate", "ground_truth", "predicted", "actions", "imagined",
                        "step_seconds", "stopped"})
    EXPECT_TRUE(j.contains(k)) << k;
}

TEST_F(RolloutTest, EvaluationWritesEveryReport) {
  EvalConfig c;
  c.model = (dir_->path() / "m").string();
  c.data = {(dir_->path() / "campus").string()};
  c.out = (dir_->path() / "eval").string();
  c.max_steps = 2;
  c.max_episodes = 1;
  c.image_episodes = 1;
  c.test_fraction = 1.0;  // every trajectory is in the test split
  c.threads = 1;
  const auto m = evaluate(c);
  for (const char* v : {"uniwm/none", "uniwm/intra", "uniwm/intra+cross", "uniwm/intra+cross/closed-loop"}) {
    ASSERT_TRUE(m["campus"].contains(v)) << v;
    const auto& r = m["campus"][v];
    EXPECT_EQ(r["episodes"], 1);
    EXPECT_GE(r["sr"].get<double>(), 0.0);
    EXPECT_GE(r["ate"].get<double>(), 0.0);
    EXPECT_GT(r["seconds_per_trajectory"].get<double>(), 0.0);
  }
  EXPECT_TRUE(m["campus"]["uniwm/intra+cross/closed-loop"].contains("collisions_per_episode"));
  // The paper's memory orderings, paired over the split's tasks, in metrics.json and table.md.
  ASSERT_TRUE(m.contains(kOrderingsKey));
  ASSERT_EQ(m[kOrderingsKey].size(), 2u) << m[kOrderingsKey].dump();
  EXPECT_EQ(m[kOrderingsKey][0]["better"], "uniwm/intra+cross");
  EXPECT_EQ(m[kOrderingsKey][1]["worse"], "uniwm/none");
  EXPECT_EQ(m[kOrderingsKey][1]["tasks"], 1);
  EXPECT_NE(test::read_bytes(dir_->path() / "eval" / "table.md").find("| uniwm/intra > uniwm/none | 1 |"), std::string::npos);
  EXPECT_GT(m["campus"]["imagination"]["tokenizer_psnr"].get<double>(), m["campus"]["imagination"]["psnr_1"].get<double>() - 50);
  // The code metrics: shares in [0, 1]; a view of n codes holds 1 to n distinct ones.
  const auto& im = m["campus"]["imagination"];
  const double per_view = ModelBundle::load(c.model).images->tokens_per_image();
  for (const char* f : {"code_agreement_1", "copy_current_code_agreement"}) {
    EXPECT_GE(im[f].get<double>(), 0.0) << f;
    EXPECT_LE(im[f].get<double>(), 1.0) << f;
  }
  for (const char* f : {"distinct_codes_1", "distinct_codes_real"}) {
    EXPECT_GE(im[f].get<double>(), 1.0) << f;
    EXPECT_LE(im[f].get<double>(), per_view) << f;
  }
  // Copying the current view (its reconstruction against the real next view): an SSIM, computed.
  EXPECT_GT(im["copy_current_ssim"].get<double>(), -1.0);
  EXPECT_LE(im["copy_current_ssim"].get<double>(), 1.0);
  EXPECT_NE(im["copy_current_ssim"].get<double>(), 0.0);
  EXPECT_NE(test::read_bytes(dir_->path() / "eval" / "table.md").find("codes as real, 1-step"), std::string::npos);
  EXPECT_NE(test::read_bytes(dir_->path() / "eval" / "table.md").find("SSIM, copying the current view"), std::string::npos);
  for (const char* f : {"metrics.json", "table.md", "trajectories.jsonl", "imagination_campus.png", "trajectories_campus_uniwm_none.png"})
    EXPECT_TRUE(std::filesystem::exists(dir_->path() / "eval" / f)) << f;
  const std::string lines = test::read_bytes(dir_->path() / "eval" / "trajectories.jsonl");
  EXPECT_EQ(std::count(lines.begin(), lines.end(), '\n'), 4);
  const auto first = nlohmann::json::parse(lines.substr(0, lines.find('\n')));
  for (const char* k : {"dataset", "trajectory", "variant", "ground_truth", "predicted", "actions", "step_seconds"})
    EXPECT_TRUE(first.contains(k)) << k;
  // Bad input fails before any long work.
  c.model = (dir_->path() / "campus").string();
  EXPECT_THROW_WITH(evaluate(c), Error, "model file 'config.json' is missing");
  c.model = (dir_->path() / "m").string();
  c.data = {(dir_->path() / "nowhere").string()};
  EXPECT_THROW_WITH(evaluate(c), Error, "not a dataset folder");
  c.data = {(dir_->path() / "campus").string(), (dir_->path() / "campus").string()};
  EXPECT_THROW_WITH(evaluate(c), Error, "two --data folders are named 'campus'");
  c.data = {(dir_->path() / "campus").string()};
  c.memory_modes = {"none", "intra", "none"};
  EXPECT_THROW_WITH(evaluate(c), Error, "--memory names 'none' twice");
}

// Two datasets without imagination metrics: pooled rows, no imagination table; the stop
// threshold override reaches the decoder (near 0: every episode stops at once; near 1: none).
TEST_F(RolloutTest, EvaluationPoolsDatasetsAndHonoursTheStopThreshold) {
  std::filesystem::create_directory_symlink(dir_->path() / "campus", dir_->path() / "campus2");
  EvalConfig c = quick_eval("eval-pooled", 2);
  c.data.push_back((dir_->path() / "campus2").string());
  for (double threshold : {1e-6, 1.0 - 1e-6}) {
    c.decoding.stop_threshold = threshold;
    const auto m = evaluate(c);
    EXPECT_FALSE(m["campus"].contains("imagination"));
    ASSERT_TRUE(m.contains("pooled"));
    EXPECT_EQ(m["pooled"]["uniwm/none"]["episodes"], 4);
    EXPECT_DOUBLE_EQ(m["pooled"]["uniwm/none"]["stopped"].get<double>(), threshold < 0.5 ? 1.0 : 0.0);
    EXPECT_DOUBLE_EQ(m["campus"]["uniwm/none"]["stopped"].get<double>(), threshold < 0.5 ? 1.0 : 0.0);
    const double mean_sr = (m["campus"]["uniwm/none"]["sr"].get<double>() + m["campus2"]["uniwm/none"]["sr"].get<double>()) / 2;
    EXPECT_DOUBLE_EQ(m["pooled"]["uniwm/none"]["sr"].get<double>(), mean_sr);
    const std::string table = test::read_bytes(dir_->path() / "eval-pooled" / "table.md");
    EXPECT_EQ(table.find("SSIM"), std::string::npos) << table;
    EXPECT_NE(table.find("| pooled | uniwm/none | 4 |"), std::string::npos) << table;
  }
  // Every trajectory is in the test split here, so the training split holds none.
  c.training_split = true;
  EXPECT_THROW_WITH(evaluate(c), Error, "no usable trajectory to evaluate");
  c.training_split = false;
  c.decoding.stop_threshold = 1.5;
  EXPECT_THROW_WITH(evaluate(c), UsageError, "--stop-threshold");
}

// --task-steps cuts each trajectory to a task of at most that many steps: the ground truth in
// trajectories.jsonl ends at that frame, and settings.json records what produced the numbers.
TEST_F(RolloutTest, TaskStepsCutTrajectoriesAndSettingsAreRecorded) {
  EvalConfig c = quick_eval("eval-task", 2);
  c.task_steps = 2;
  c.max_steps = 3;
  c.decoding.bins = worldmodel::BinChoice::Median;
  evaluate(c);
  std::ifstream lines(dir_->path() / "eval-task" / "trajectories.jsonl");
  int rows = 0;
  for (std::string line; std::getline(lines, line); ++rows) EXPECT_EQ(nlohmann::json::parse(line)["ground_truth"].size(), 3u) << line;
  EXPECT_EQ(rows, 2);
  const auto settings = nlohmann::json::parse(test::read_bytes(dir_->path() / "eval-task" / "settings.json"));
  EXPECT_EQ(settings["task_steps"], 2);
  EXPECT_EQ(settings["max_steps"], 3);
  EXPECT_EQ(settings["bin_choice"], "median");
  EXPECT_DOUBLE_EQ(settings["stop_threshold"].get<double>(), bundle_->decoding.stop_threshold);
  c.task_steps = -1;
  EXPECT_THROW_WITH(evaluate(c), UsageError, "--task-steps");
}

// --image-temperature/--image-top-p sample the image substep alone (the official code's 0.7 and
// 0.9), actions stay greedy; settings.json records both; a top-p of 0 is refused.
TEST_F(RolloutTest, ImageSamplingOverridesReachTheImageSubstepOnly) {
  EvalConfig c = quick_eval("eval-image-sampling", 1);
  c.image_decoding.temperature = 0.7f;
  c.image_decoding.top_p = 0.9f;
  const EvalModels m = EvalModels::load(c);
  ASSERT_TRUE(m.main.image_decoding);
  EXPECT_FLOAT_EQ(m.main.image_decoding->sampling.temperature, 0.7f);
  EXPECT_FLOAT_EQ(m.main.image_decoding->sampling.top_p, 0.9f);
  EXPECT_FLOAT_EQ(m.main.decoding.sampling.temperature, bundle_->decoding.sampling.temperature);
  EXPECT_EQ(m.main.image_decoding->bins, m.main.decoding.bins);
  evaluate(c, m);
  const auto settings = nlohmann::json::parse(test::read_bytes(dir_->path() / "eval-image-sampling" / "settings.json"));
  EXPECT_DOUBLE_EQ(settings["image_sampling"]["temperature"].get<double>(), 0.7f);
  EXPECT_DOUBLE_EQ(settings["sampling"]["temperature"].get<double>(), 0.0);
  EXPECT_FLOAT_EQ(settings["image_sampling"]["top_p"].get<float>(), 0.9f);
  c.image_decoding.top_p = 0.0f;
  EXPECT_THROW_WITH(EvalModels::load(c), UsageError, "--image-top-p");
  // Without the options the image substep decodes as the actions do.
  EXPECT_FALSE(EvalModels::load(quick_eval("eval-image-sampling", 1)).main.image_decoding);
  // --image-code-choice nearest_mean holds for the image substep alone, and is recorded.
  EvalConfig n = quick_eval("eval-image-codes", 1);
  n.image_decoding.codes = worldmodel::CodeChoice::NearestMean;
  const EvalModels nm = EvalModels::load(n);
  ASSERT_TRUE(nm.main.image_decoding);
  EXPECT_EQ(nm.main.image_decoding->codes, worldmodel::CodeChoice::NearestMean);
  EXPECT_EQ(nm.main.decoding.codes, worldmodel::CodeChoice::Mode);
  evaluate(n, nm);
  EXPECT_EQ(nlohmann::json::parse(test::read_bytes(dir_->path() / "eval-image-codes" / "settings.json"))["image_code_choice"], "nearest_mean");
}

// tools/eval_v2.sh, the benchmark's evaluation as RESULTS reports it: one table per split
// (in-domain with every memory variant, unseen worlds, offroad), each with its closed loop.
// Without a model or with a split missing, it stops at once and names what is missing.
TEST_F(RolloutTest, TheV2EvaluationScriptWritesEverySplitsTable) {
  const auto data = dir_->path() / "v2";
  for (const char* name : {"corridor", "office", "campus", "park", "offroad"})
    for (const std::string suffix : {"", "-unseen"}) {
      if (std::string(name) == "offroad" && !suffix.empty()) continue;
      sim::GenerateConfig g;
      g.style = sim::parse_style(name);
      g.benchmark = 2;
      g.trajectories = 1;
      g.seed = 3;
      sim::generate_dataset(g, data / (name + suffix));
    }
  const std::string script = std::string(UNIWM_SOURCE_DIR) + "/tools/eval_v2.sh";
  const std::string env = std::string("UNIWM_CLI=") + UNIWM_CLI + " ";
  const auto out = dir_->path() / "eval-v2";
  const auto ok = test::run_command(env + script + " --model " + (dir_->path() / "m").string() + " --data " + data.string() +
                                    " --out " + out.string() + " --tasks 1 --threads 1 --test-fraction 1 2>&1");
  ASSERT_EQ(ok.exit_code, 0) << ok.out;
  const std::map<std::string, std::vector<std::string>> variants = {
      {"in-domain", {"uniwm/none", "uniwm/intra", "uniwm/intra+cross", "uniwm/intra+cross/closed-loop"}},
      {"unseen", {"uniwm/intra+cross", "uniwm/intra+cross/closed-loop"}},
      {"offroad", {"uniwm/intra+cross", "uniwm/intra+cross/closed-loop"}}};
  for (const auto& [split, names] : variants) {
    const std::string table = test::read_bytes(out / split / "table.md");
    for (const auto& v : names) EXPECT_NE(table.find("| " + v + " |"), std::string::npos) << split << ": " << v << "\n" << table;
    EXPECT_TRUE(std::filesystem::exists(out / split / "maps") && !std::filesystem::is_empty(out / split / "maps")) << split << ": no episode maps";
  }
  const auto no_model = test::run_command(env + script + " --data " + data.string() + " 2>&1");
  EXPECT_EQ(no_model.exit_code, 2);
  EXPECT_NE(no_model.out.find("--model"), std::string::npos) << no_model.out;
  std::filesystem::remove_all(data / "park-unseen");
  const auto missing = test::run_command(env + script + " --model " + (dir_->path() / "m").string() + " --data " + data.string() + " 2>&1");
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.out.find("park-unseen"), std::string::npos) << missing.out;
}

// An episode's sheet: its map (legend lines wide enough to read whole) over the views along the
// way: the goal view, then per step what the robot sees at its predicted pose (rendered in its
// world) over what it imagined for that step; a step without a view (a Stop) leaves a grey cell.
TEST_F(RolloutTest, AnEpisodeSheetShowsTheSeenAndImaginedViewsOfEachStep) {
  const auto g = planner::generator_of(dir_->path() / "campus");
  ASSERT_TRUE(g);
  const sim::World world = sim::world_for(*g, 0);
  const auto eps = dataset::load_episodes(dir_->path() / "campus");
  CodeCache codes(*bundle_->images);
  EpisodeRecord r;
  r.dataset = "campus";
  r.trajectory = eps[0].trajectory;
  r.variant = "uniwm/intra+cross/closed-loop";
  r.step_length = eps[0].step_length;
  auto metres = [&](const dataset::Pose2& p) { return dataset::Pose2{p.x * r.step_length, p.y * r.step_length, p.yaw}; };
  r.start = metres(eps[0].poses[0]);
  r.goal = metres(eps[0].poses[2]);
  r.predicted = {r.start, metres(eps[0].poses[1]), metres(eps[0].poses[2])};
  r.ground_truth = r.predicted;
  r.steps.resize(2);
  r.steps[0].imagined = codes.codes(eps[0].frames[1]);
  r.steps[1].stop = true;  // no view
  r.stopped = r.success = true;
  const cv::Mat map = draw_episode_map(world, r);
  const cv::Mat sheet = draw_episode_sheet(world, g->render, r, *bundle_->images);
  constexpr int side = 96, gap = 4, label = 96;
  ASSERT_EQ(sheet.rows, map.rows + 3 * (side + gap) + gap);
  ASSERT_GE(sheet.cols, map.cols);
  const std::string first_line = r.trajectory + " (" + r.variant + ")";
  EXPECT_GE(map.cols, cv::getTextSize(first_line, cv::FONT_HERSHEY_SIMPLEX, 0.45, 1, nullptr).width);
  auto cell = [&](int row, int col) {
    return sheet(cv::Rect(label + gap + col * (side + gap), map.rows + gap + row * (side + gap), side, side));
  };
  auto enlarged = [&](const cv::Mat& v) {
    cv::Mat out;
    cv::resize(v, out, {side, side}, 0, 0, cv::INTER_NEAREST);
    return out;
  };
  const sim::Renderer renderer(world, g->render);
  cv::Mat seen;
  renderer.render({r.predicted[1].x, r.predicted[1].y, r.predicted[1].yaw}, seen);
  EXPECT_EQ(cv::norm(cell(1, 0), enlarged(seen), cv::NORM_INF), 0.0) << "the first step's seen view is not the view at its predicted pose";
  EXPECT_EQ(cv::norm(cell(2, 0), enlarged(bundle_->images->decode(r.steps[0].imagined)), cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::mean(cell(2, 1)), cv::Scalar(200, 200, 200, 0)) << "a Stop imagines no view: its cell stays grey";
  cv::Mat goal;
  renderer.render({r.goal->x, r.goal->y, r.goal->yaw}, goal);
  EXPECT_EQ(cv::norm(cell(0, 0), enlarged(goal), cv::NORM_INF), 0.0);
}

// tools/task_breakdown.py reads an eval's trajectories.jsonl. Its first-move line correlates the
// first predicted move with the recorded one in the start pose's frame: a rollout whose first
// move is the recorded one, halved, correlates 1.000 in dy and dyaw, whatever each start pose.
// The rollouts turn out and back (none of their turning adds up) where the recorded paths keep
// turning one way (all of it does), and one imagined view in two repeats the one before.
// A line that is not a trajectory record is refused with its file and line.
TEST(TaskBreakdown, TheFirstMoveIsReadInTheStartPosesFrame) {
  test::TempDir dir;
  const auto file = dir.path() / "trajectories.jsonl";
  {
    std::ofstream out(file);
    for (int i = 0; i < 6; ++i) {
      const double yaw0 = 0.9 * i - 2.0, dy = 0.05 * (i % 3) - 0.04, dyaw = 0.1 * ((i * 7) % 5) - 0.2;
      auto at = [&](double forward, double side, double turn) {
        return nlohmann::json::array({1.0 + forward * std::cos(yaw0) - side * std::sin(yaw0), 2.0 + forward * std::sin(yaw0) + side * std::cos(yaw0),
                                      yaw0 + turn});
      };
      nlohmann::json r{{"variant", "uniwm/none"}, {"success", i % 2 == 0}, {"stopped", false},
                       {"ground_truth", {at(0, 0, 0), at(0.5, dy, dyaw), at(1.0, 3 * dy, 2 * dyaw)}},
                       {"predicted", {at(0, 0, 0), at(0.5, dy / 2, dyaw / 2), at(1.0, dy, 0)}},
                       {"imagined", {{1, 2}, {1, 2}, {3, 4}}}};
      out << r.dump() << "\n";
    }
  }
  const std::string tool = std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tools/task_breakdown.py ";
  const auto r = test::run_command(tool + file.string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("uniwm/none: 6 tasks, SR 0.500"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("first move (6 tasks), correlation with the recorded one: dy 1.000, dyaw 1.000"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("turning that adds up, full-length tasks: rollout 0.000, recorded 1.000"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("imagined views equal to the one before: 0.500 of 12"), std::string::npos) << r.out;
  std::ofstream(file, std::ios::app) << "{\"variant\": \"uniwm/none\"}\n";
  const auto bad = test::run_command(tool + file.string() + " 2>&1");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.out.find(file.string() + ":7: not a trajectory record"), std::string::npos) << bad.out;
}

}  // namespace
}  // namespace uniwm::planner
