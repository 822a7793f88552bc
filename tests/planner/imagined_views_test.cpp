#include "planner/imagined_views.h"

#include <gtest/gtest.h>

#include <fstream>
#include <set>

#include "../test_util.h"
#include "planner/local_components.h"
#include "planner/sample_stream.h"
#include "planner/trainer.h"
#include "planner_data.h"
#include "worldmodel/error.h"

namespace uniwm::planner {
namespace fs = std::filesystem;
namespace {

// A tiny model and its imagined views of two training tasks per dataset, made once.
class ImaginedViewsTest : public TrainerTest {
 protected:
  static void SetUpTestSuite() {
    TrainerTest::SetUpTestSuite();
    train(TrainConfig::from_json(config("imv", 1), "imv"));
    ImagineConfig c;
    c.model = (dir_->path() / "imv").string();
    c.data = config("imv", 1).at("data").get<std::vector<std::string>>();
    c.max_tasks = 2;
    c.threads = 1;
    c.out = views_file().string();
    summary_ = imagine_training_views(c);
  }
  static fs::path views_file() { return dir_->path() / "imv.jsonl"; }
  static ModelBundle model() { return ModelBundle::load(dir_->path() / "imv"); }
  static std::vector<dataset::Episode> training_tasks() {
    const auto c = TrainConfig::from_json(config("imv", 1), "imv");
    return split_episodes(c.data, c.test_fraction, c.split_seed, false);
  }
  static ImaginedViews load(const ModelBundle& m, const fs::path& file) {
    return ImaginedViews::load({file.string()}, m.images->tokens_per_image(), m.images->codebook_size());
  }
  // The codes of the third image of a planner prompt (start, goal, current).
  static std::vector<int> current_codes(const ModelBundle& m, const TrainingSequence& seq) {
    int images = 0;
    std::vector<int> codes;
    for (int t : seq.tokens) {
      if (t == m.vocab.begin_image()) ++images;
      else if (images == 3 && m.vocab.kind(t) == worldmodel::TokenKind::Image) codes.push_back(m.vocab.image_code(t));
    }
    return codes;
  }
  static void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }
  static inline ImagineSummary summary_;
};

TEST_F(ImaginedViewsTest, EachViewIsTheModelsOwnRolloutUnderTheRecordedActions) {
  EXPECT_EQ(summary_.tasks + summary_.tasks_without_view, 4);  // two per dataset
  ASSERT_GT(summary_.tasks, 0);
  const ModelBundle m = model();
  const ImaginedViews views = load(m, views_file());
  EXPECT_EQ(views.tasks(), static_cast<std::size_t>(summary_.tasks));
  LocalBackbone backbone(m);
  CodeCache codes(*m.images);
  const RolloutContext ctx{m.vocab, m.text, m.prompt_template, m.images.get()};
  int checked = 0;
  for (const auto& task : training_tasks()) {
    if (!views.covers(task)) continue;
    EXPECT_EQ(views.view(task, 0), nullptr) << "the start view is real";
    EXPECT_EQ(views.view(task, task.steps() + 1), nullptr);
    // Step 1 from the real start, step 2 from the imagined step 1: an open-loop rollout.
    worldmodel::PromptInputs in = prompt_inputs(codes, task, 0, task.steps(), 0);
    std::vector<int> current = codes.codes(task.frames[0]);
    for (int t = 0; t < 2; ++t) {
      in.current = current;
      const auto bins = m.vocab.actions().encode(std::vector<double>(task.actions[t].data(), task.actions[t].data() + 3));
      const auto expected = imagine_view(m, ctx, backbone, in, bins);
      ASSERT_TRUE(expected);
      ASSERT_NE(views.view(task, t + 1), nullptr);
      EXPECT_EQ(*views.view(task, t + 1), *expected) << task.trajectory << " frame " << t + 1;
      current = *expected;
    }
    ++checked;
  }
  EXPECT_EQ(checked, summary_.tasks);
}

TEST_F(ImaginedViewsTest, PlannerAndWorldDrawsTakeTheImaginedCurrentViewAndTrainingRecordsIt) {
  const ModelBundle m = model();
  const ImaginedViews views = load(m, views_file());
  std::set<std::vector<int>> imagined;
  for (const auto& task : training_tasks())
    for (int f = 1; views.covers(task) && f <= task.steps(); ++f) imagined.insert(*views.view(task, f));
  auto stream_config = [&](double share) {
    auto j = config("imv-train", 2);
    j["augment"] = {{"imagined_views", share}, {"imagined_view_files", share > 0 ? std::vector<std::string>{views_file().string()} : std::vector<std::string>{}}};
    return TrainConfig::from_json(j, "imagined");
  };
  const auto tasks = training_tasks();
  auto count_imagined = [&](const TrainConfig& c, bool world) {
    SampleStream stream(c, m, tasks);
    int in_set = 0;
    for (long k = 0; k < 40; k += 2) in_set += imagined.count(current_codes(m, stream.next(k, world))) > 0;
    return in_set;
  };
  for (bool world : {false, true}) {
    EXPECT_EQ(count_imagined(stream_config(1.0), world), 20) << (world ? "world-model draws" : "planner draws");
    EXPECT_LT(count_imagined(stream_config(0.0), world), 20) << "real frames are not the imagined views";
  }

  const TrainConfig c = stream_config(1.0);
  train(c);
  const auto saved = nlohmann::json::parse(test::read_bytes(dir_->path() / "imv-train" / "train_config.json"));
  EXPECT_DOUBLE_EQ(saved.at("augment").at("imagined_views").get<double>(), 1.0);
  EXPECT_EQ(saved.at("augment").at("imagined_view_files").at(0).get<std::string>(), views_file().string());
}

TEST_F(ImaginedViewsTest, BadFilesAndSettingsAreRefusedNamingTheLineOrField) {
  const ModelBundle m = model();
  const int n = m.images->tokens_per_image();
  const std::string header = R"({"uniwm_imagined_views": 1, "model": "x", "tokens_per_image": )" + std::to_string(n) + "}\n";
  std::string codes = "[";
  for (int i = 0; i < n; ++i) codes += (i ? "," : "") + std::to_string(i % 4);
  codes += "]";
  const std::string task = R"({"dataset": "park", "trajectory": "t", "first_frame": 0, "steps": 1, "views": [)" + codes + "]}\n";
  const fs::path bad = dir_->path() / "bad.jsonl";
  auto refused = [&](const std::string& text, const std::string& expected) {
    write(bad, text);
    test::expect_error_containing([&] { load(m, bad); }, {expected});
  };
  refused("{\"model\": \"x\"}\n", "bad.jsonl:1: not an imagined-views file");
  refused(R"({"uniwm_imagined_views": 1, "tokens_per_image": 3})" "\n", "bad.jsonl:1: views of 3 codes");
  refused(header + "not json\n", "bad.jsonl:2: not JSON");
  refused(header + R"({"dataset": "park", "trajectory": "t", "first_frame": 0, "steps": 1, "views": [[1, 2]]})" "\n",
          "bad.jsonl:2: a view is not an array of " + std::to_string(n) + " codes");
  std::string out_of_range = task;
  out_of_range.replace(out_of_range.find("[0,"), 3, "[999,");
  refused(header + out_of_range, "bad.jsonl:2: code 999 is not in [0, " + std::to_string(m.images->codebook_size()) + ")");
  refused(header + R"({"dataset": "park", "trajectory": "t", "first_frame": 0, "steps": 2, "views": [)" + codes + "]}\n",
          "bad.jsonl:2: field 'views' must hold 'steps' (2) views");
  refused(header + R"({"dataset": "park", "first_frame": 0, "steps": 1, "views": []})" "\n", "bad.jsonl:2:");
  refused(header + task + task, "bad.jsonl:3: task park/t@0 is already given at");
  refused("", "bad.jsonl' is empty");
  test::expect_error_containing([&] { load(m, dir_->path() / "missing.jsonl"); }, {"cannot open"});

  // Views of another split: the step count does not match the task's.
  const auto tasks = training_tasks();
  const dataset::Episode& first = tasks.at(0);
  write(bad, header + R"({"dataset": ")" + first.dataset + R"(", "trajectory": ")" + first.trajectory + R"(", "first_frame": )" +
                 std::to_string(first.first_frame) + R"(, "steps": 1, "views": [)" + codes + "]}\n");
  const ImaginedViews other = load(m, bad);
  test::expect_error_containing([&] { other.view(first, 1); }, {"made for other data or another split"});

  for (const auto& [augment, field] : std::vector<std::pair<nlohmann::json, std::string>>{
           {{{"imagined_views", 0.5}}, "'augment.imagined_views' (> 0) and 'augment.imagined_view_files'"},
           {{{"imagined_view_files", {"a.jsonl"}}}, "'augment.imagined_views' (> 0) and 'augment.imagined_view_files'"},
           {{{"imagined_views", 1.5}, {"imagined_view_files", {"a.jsonl"}}}, "'augment.imagined_views' must be in [0, 1]"},
           {{{"imagined_views", 0.5}, {"imagined_view_files", "a.jsonl"}}, "'augment.imagined_view_files' must be an array"}}) {
    auto j = config("bad", 1);
    j["augment"] = augment;
    test::expect_error_containing([&] { TrainConfig::from_json(j, "bad.json"); }, {field});
  }
}

}  // namespace
}  // namespace uniwm::planner
