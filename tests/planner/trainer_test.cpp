#include "planner/trainer.h"
#include "planner/image_pixel_map.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <set>

#include "../test_util.h"
#include "planner_data.h"
#include "planner/action_prompt.h"
#include "planner/sample_stream.h"
#include "planner/sim_views.h"
#include "planner/action_probe.h"
#include "planner/stop_probe.h"
#include "planner/token_probe.h"
#include "worldmodel/peft_adapter.h"
#include "worldmodel/image_tokenizer.h"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include "sim/generator.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"

namespace uniwm::planner {
namespace fs = std::filesystem;
namespace {


bool same_bytes(const fs::path& a, const fs::path& b) { return test::read_bytes(a) == test::read_bytes(b); }

// A sign decision on one action dimension: its positive bins against its negative ones, with
// the recorded sign as the target, at the position whose logits predict that dimension.
void expect_sign_decision(const ModelBundle& m, const worldmodel::GroupDecisionTerm& d, const worldmodel::Segment& dim, bool positive,
                          int position, float scale) {
  EXPECT_EQ(d.first.offset, dim.offset);
  EXPECT_EQ(d.first.size, dim.size / 2);
  EXPECT_EQ(d.second.offset, dim.offset + dim.size / 2);
  EXPECT_EQ(m.vocab.action_bin(d.first.offset).negative, false);
  EXPECT_EQ(m.vocab.action_bin(d.second.offset).negative, true);
  EXPECT_EQ(d.targets[0].first, positive);
  EXPECT_EQ(d.targets[0].position, position);
  EXPECT_FLOAT_EQ(d.scale, scale);
}

TEST_F(TrainerTest, SameSeedSameModelAndResumeContinuesExactly) {
  train(TrainConfig::from_json(config("a", 4), "a"));
  train(TrainConfig::from_json(config("b", 4), "b"));
  EXPECT_TRUE(same_bytes(dir_->path() / "a" / "model.safetensors", dir_->path() / "b" / "model.safetensors"));
  // Killed during step 3 (after the step-2 checkpoint), then resumed: the same bytes at step 4.
  struct Killed {};
  EXPECT_THROW(train(TrainConfig::from_json(config("c", 4), "c"),
                     [](const TrainProgress& p) {
                       if (p.step == 3) throw Killed{};
                     }),
               Killed);
  // A resume with another architecture is refused at once, and the checkpoint is left alone.
  auto wider = config("c", 4);
  wider["model"]["hidden_size"] = wider["model"]["hidden_size"].get<int>() * 2;
  const auto before = test::read_bytes(dir_->path() / "c" / "model.safetensors");
  test::expect_error_containing([&] { train(TrainConfig::from_json(wider, "c")); }, {"resuming", "model.hidden_size", "another architecture"});
  EXPECT_EQ(test::read_bytes(dir_->path() / "c" / "model.safetensors"), before);
  train(TrainConfig::from_json(config("c", 4), "c"));
  EXPECT_TRUE(same_bytes(dir_->path() / "a" / "model.safetensors", dir_->path() / "c" / "model.safetensors"));
  EXPECT_TRUE(same_bytes(dir_->path() / "a" / "optimizer.safetensors", dir_->path() / "c" / "optimizer.safetensors"));
  // The folder is a complete model: it loads, and its parts agree.
  const ModelBundle m = ModelBundle::load(dir_->path() / "a");
  EXPECT_EQ(m.model->config().vocab_size, m.vocab.size());
  EXPECT_EQ(m.images->codebook_size(), 32);
  EXPECT_EQ(m.memory.layers, (std::vector<int>{0, 1}));
  EXPECT_DOUBLE_EQ(m.step_length, 0.5);
}

TEST_F(TrainerTest, TrainingLowersBothLosses) {
  auto c = config("d", 40);
  c["batch"] = 6;
  c["checkpoint_every"] = 100;
  c["optimizer"] = {{"lr", 0.003}};
  std::vector<TrainProgress> seen;
  train(TrainConfig::from_json(c, "d"), [&](const TrainProgress& p) { seen.push_back(p); });
  ASSERT_EQ(seen.size(), 40u);
  auto mean = [&](int from, int to, bool world) {
    double s = 0;
    for (int i = from; i < to; ++i) s += world ? seen[i].world_loss : seen[i].plan_loss;
    return s / (to - from);
  };
  EXPECT_LT(mean(30, 40, false), 0.9 * mean(0, 10, false));
  EXPECT_LT(mean(30, 40, true), mean(0, 10, true));
}

// compact_pose: the pose slot shows the current pose in the start's frame (x ahead, y to the
// left), in both roles' prompts; nothing else changes. A fine-tune of a compact model adopts it
// when its config names it, and a prompt without a current pose is refused.
TEST_F(TrainerTest, CompactPosePromptsShowTheCurrentPoseInTheStartsFrameAndACompactModelTakesItOn) {
  using worldmodel::PromptTemplate;
  worldmodel::PromptInputs pose;
  pose.start_pose = {1.0, 2.0, M_PI / 2};
  pose.current_pose = worldmodel::PosePrompt{0.5, 3.0, M_PI / 2 + 0.1};
  const auto seen = worldmodel::prompt_pose(pose, PromptTemplate::CompactPose);
  EXPECT_NEAR(seen.x, 1.0, 1e-12);  // 1 ahead: the start faces +y
  EXPECT_NEAR(seen.y, 0.5, 1e-12);  // 0.5 to its left (-x)
  EXPECT_NEAR(seen.yaw, 0.1, 1e-12);
  EXPECT_DOUBLE_EQ(worldmodel::prompt_pose(pose, PromptTemplate::Compact).x, 1.0);  // the start pose
  pose.current_pose.reset();
  test::expect_error_containing([&] { worldmodel::prompt_pose(pose, PromptTemplate::CompactPose); }, {"compact_pose", "no current pose"});
  EXPECT_EQ(worldmodel::parse_prompt_template("compact_pose"), PromptTemplate::CompactPose);
  EXPECT_EQ(worldmodel::to_string(PromptTemplate::CompactPose), "compact_pose");

  train(TrainConfig::from_json(config("pose-base", 1), "pose-base"));
  const ModelBundle base = ModelBundle::load(dir_->path() / "pose-base");
  const auto eps = dataset::load_episodes(dir_->path() / "park");
  CodeCache codes(*base.images);
  const auto in = prompt_inputs(codes, eps[0], 0, eps[0].steps(), 3);
  ASSERT_TRUE(in.current_pose.has_value());
  EXPECT_DOUBLE_EQ(in.current_pose->x, eps[0].poses[3].x);
  const std::string shown = worldmodel::format_pose(worldmodel::prompt_pose(in, PromptTemplate::CompactPose), PromptTemplate::CompactPose);
  ASSERT_NE(shown, worldmodel::format_pose(in.start_pose, PromptTemplate::Compact));
  // The text after the current view (the action prompt) and after the action (the world model's).
  auto text_of = [&](const std::vector<int>& tokens, int from, int to) {
    std::vector<int> ids;
    for (int i = from; i < to; ++i) ids.push_back(base.vocab.text_id(tokens[i]));
    return base.text.decode(ids);
  };
  const auto act = action_prompt(base.vocab, base.text, PromptTemplate::CompactPose, in);
  const int after_view = act.current_span.offset + act.current_span.size + 1;
  EXPECT_EQ(text_of(act.tokens, after_view, static_cast<int>(act.tokens.size()) - 1), shown);
  const auto compact = action_prompt(base.vocab, base.text, PromptTemplate::Compact, in);
  EXPECT_TRUE(std::equal(compact.tokens.begin(), compact.tokens.begin() + after_view, act.tokens.begin()));
  const auto bins = base.vocab.actions().encode(std::vector<double>{0.5, 0.0, 0.1});
  const auto see = worldmodel::visualization_prompt(base.vocab, base.text, PromptTemplate::CompactPose, in, bins);
  const int after_action = 1 + static_cast<int>(base.text.encode("see").size() + bins.size());  // <bos> see <bins>
  const int start_image = static_cast<int>(std::find(see.tokens.begin(), see.tokens.end(), base.vocab.begin_image()) - see.tokens.begin());
  EXPECT_EQ(text_of(see.tokens, after_action, start_image), shown);

  auto fine = config("pose-fine", 1);
  fine["init_from"] = (dir_->path() / "pose-base").string();
  fine["image_embeddings"] = "random";
  fine["prompt_template"] = "compact_pose";
  train(TrainConfig::from_json(fine, "pose-fine"));
  EXPECT_EQ(ModelBundle::load(dir_->path() / "pose-fine").prompt_template, PromptTemplate::CompactPose);
  EXPECT_EQ(ModelBundle::load(dir_->path() / "pose-base").prompt_template, PromptTemplate::Compact);
}

// world_anchor start_view: the world-model samples show the start view in the current view's
// slot and the current pose in the pose slot; it needs compact_pose (refused otherwise, in the
// config and in a model folder), and a resumed compact run can take both on.
TEST_F(TrainerTest, AStartViewAnchoredWorldModelLearnsToImagineFromTheStartAtTheCurrentPose) {
  using worldmodel::PromptTemplate;
  auto wrong = config("anchor-wrong", 1);
  wrong["world_anchor"] = "start_view";
  test::expect_error_containing([&] { TrainConfig::from_json(wrong, "anchor.json"); }, {"anchor.json", "world_anchor", "compact_pose"});
  wrong["world_anchor"] = "goal_view";
  test::expect_error_containing([&] { TrainConfig::from_json(wrong, "anchor.json"); }, {"anchor.json", "world_anchor", "goal_view"});

  // A compact run, resumed with more steps as compact_pose anchored at the start view.
  train(TrainConfig::from_json(config("anchor", 1), "anchor"));
  auto resumed = config("anchor", 2);
  resumed["prompt_template"] = "compact_pose";
  resumed["world_anchor"] = "start_view";
  train(TrainConfig::from_json(resumed, "anchor"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "anchor");
  EXPECT_EQ(m.prompt_template, PromptTemplate::CompactPose);
  EXPECT_EQ(m.world_anchor, WorldAnchor::StartView);
  EXPECT_EQ(worldmodel::read_json_file(dir_->path() / "anchor" / "uniwm.json", "settings").at("world_anchor"), "start_view");

  const auto eps = dataset::load_episodes(dir_->path() / "park");
  CodeCache codes(*m.images);
  const auto sample = dataset::world_model_samples(eps[0])[3];
  ASSERT_EQ(sample.current, 3);
  const auto seq = world_sequence(m, codes, sample, worldmodel::codebook_distances(m.images->codebook(), false), LossWeights{});
  auto in = prompt_inputs(codes, eps[0], sample.start, sample.goal, sample.current);
  in.current = in.start;
  const auto bins = m.vocab.actions().encode(std::vector<double>(sample.action.data(), sample.action.data() + 3));
  const auto want = worldmodel::visualization_prompt(m.vocab, m.text, PromptTemplate::CompactPose, in, bins).tokens;
  ASSERT_GT(seq.tokens.size(), want.size());
  EXPECT_TRUE(std::equal(want.begin(), want.end(), seq.tokens.begin())) << "start view as the current one, the current pose shown";
  const auto& next = codes.codes(eps[0].frames.at(sample.next));
  for (std::size_t k = 0; k < next.size(); ++k) EXPECT_EQ(m.vocab.image_code(seq.tokens[want.size() + 1 + k]), next[k]);
  ModelBundle chained = ModelBundle::load(dir_->path() / "anchor");
  chained.world_anchor = WorldAnchor::CurrentView;
  const auto unanchored = world_sequence(chained, codes, sample, worldmodel::codebook_distances(m.images->codebook(), false), LossWeights{});
  EXPECT_FALSE(std::equal(want.begin(), want.end(), unanchored.tokens.begin())) << "the current-view model shows frame 3";

  // A folder that says start_view with another template is refused, naming the field.
  auto settings = worldmodel::read_json_file(dir_->path() / "anchor" / "uniwm.json", "settings");
  settings["prompt_template"] = "compact";
  worldmodel::write_json_file(dir_->path() / "anchor" / "uniwm.json", settings);
  test::expect_error_containing([&] { ModelBundle::load(dir_->path() / "anchor"); }, {"uniwm.json", "world_anchor", "compact_pose"});
}

TEST_F(TrainerTest, PromptsHaveThePaperOrderAndTheCurrentSpan) {
  train(TrainConfig::from_json(config("e", 1), "e"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "e");
  const auto eps = dataset::load_episodes(dir_->path() / "park");
  CodeCache codes(*m.images);
  const auto in = prompt_inputs(codes, eps[0], 0, eps[0].steps(), 2);
  for (auto t : {worldmodel::PromptTemplate::Compact, worldmodel::PromptTemplate::Paper}) {
    const auto p = action_prompt(m.vocab, m.text, t, in);
    EXPECT_EQ(p.tokens.front(), m.vocab.bos());
    EXPECT_EQ(p.tokens.back(), m.vocab.end_of_turn());
    int images = 0;
    for (int id : p.tokens) images += id == m.vocab.begin_image();
    EXPECT_EQ(images, 3);
    ASSERT_EQ(p.current_span.size, 64);
    EXPECT_EQ(p.tokens[p.current_span.offset - 1], m.vocab.begin_image());
    EXPECT_EQ(p.tokens[p.current_span.offset + 64], m.vocab.end_image());
    for (int k = 0; k < 64; ++k) EXPECT_EQ(m.vocab.image_code(p.tokens[p.current_span.offset + k]), in.current[k]);
  }
  const auto sample = dataset::planner_samples(eps[0])[1];
  const auto seq = planner_sequence(m, codes, sample, LossWeights{});
  ASSERT_EQ(seq.loss.restricted.size(), 3u);
  // The first action token also learns Stop-versus-move over the whole vocabulary.
  ASSERT_EQ(seq.loss.cross_entropy.size(), 1u);
  EXPECT_EQ(seq.loss.cross_entropy[0].targets[0].target, seq.tokens[seq.tokens.size() - 3]);
  EXPECT_EQ(seq.loss.cross_entropy[0].targets[0].position, static_cast<int>(seq.tokens.size()) - 4);
  LossWeights paper_only;
  paper_only.stop_decision = 0.0f;
  EXPECT_TRUE(planner_sequence(m, codes, sample, paper_only).loss.cross_entropy.empty());
  EXPECT_EQ(m.vocab.action_bin(seq.tokens.back()).dim, 2);
  const auto stop = planner_sequence(m, codes, dataset::planner_samples(eps[0]).back(), LossWeights{});
  EXPECT_EQ(stop.tokens.back(), m.vocab.stop());
  EXPECT_TRUE(stop.loss.decisions.empty());
  // The binary Stop-versus-move decision, at the first target position, on both kinds.
  LossWeights binary;
  binary.stop_vs_move = 4.0f;
  for (const auto& s : {dataset::planner_samples(eps[0])[1], dataset::planner_samples(eps[0]).back()}) {
    const auto q = planner_sequence(m, codes, s, binary);
    ASSERT_EQ(q.loss.decisions.size(), 1u);
    const auto& d = q.loss.decisions[0];
    EXPECT_EQ(d.first.offset, m.vocab.stop());
    EXPECT_EQ(d.second.offset, m.vocab.action_dim(0).offset);
    ASSERT_EQ(d.targets.size(), 1u);
    EXPECT_EQ(d.targets[0].first, s.stop);
    EXPECT_EQ(d.targets[0].position, static_cast<int>(q.tokens.size()) - (s.stop ? 2 : 4));
    EXPECT_FLOAT_EQ(d.scale, 4.0f);
  }
  // The turn-direction decision: positive against negative yaw bins at the yaw position, only on
  // move samples that turn by more than the threshold.
  LossWeights turning;
  turning.turn_sign = 3.0f;
  turning.turn_threshold = 0.1f;
  const worldmodel::Segment yaw = m.vocab.action_dim(2);
  int turns = 0, straights = 0;
  for (const auto& e : eps)
    for (const auto& s : dataset::planner_samples(e)) {
      const auto q = planner_sequence(m, codes, s, turning);
      const bool turn = !s.stop && std::abs(s.action[2]) > 0.1;
      ASSERT_EQ(q.loss.decisions.size(), turn ? 1u : 0u);
      if (!turn) {
        ++straights;
        continue;
      }
      ++turns;
      expect_sign_decision(m, q.loss.decisions[0], yaw, s.action[2] > 0, static_cast<int>(q.tokens.size()) - 2, 3.0f);  // the yaw bin's logits
    }
  EXPECT_GT(turns, 0);
  EXPECT_GT(straights, 0);
  // The lateral decision: positive against negative dy bins at the dy position, on move samples
  // whose |dy| exceeds its threshold; alone here, and beside the turn decision.
  LossWeights lateral;
  lateral.lateral_sign = 2.0f;
  lateral.lateral_threshold = 0.02f;
  const worldmodel::Segment dy = m.vocab.action_dim(1);
  int sideways = 0, both = 0;
  for (const auto& e : eps)
    for (const auto& s : dataset::planner_samples(e)) {
      const bool side = !s.stop && std::abs(s.action[1]) > 0.02;
      const auto q = planner_sequence(m, codes, s, lateral);
      ASSERT_EQ(q.loss.decisions.size(), side ? 1u : 0u);
      if (side) {
        ++sideways;
        expect_sign_decision(m, q.loss.decisions[0], dy, s.action[1] > 0, static_cast<int>(q.tokens.size()) - 3, 2.0f);  // the dy bin's logits
      }
      LossWeights all = lateral;
      all.turn_sign = 3.0f;
      const bool turn = !s.stop && std::abs(s.action[2]) > all.turn_threshold;
      const auto r = planner_sequence(m, codes, s, all);
      EXPECT_EQ(r.loss.decisions.size(), static_cast<std::size_t>(side) + static_cast<std::size_t>(turn));
      if (side && turn) ++both;
    }
  EXPECT_GT(sideways, 0);
  EXPECT_GT(both, 0);
}

TEST_F(TrainerTest, ActionBinSigmaSpreadsEachTargetOverItsNeighbouringBins) {
  auto c = config("sigma", 2);
  c["loss"] = {{"action_bin_sigma", 2.0}};
  train(TrainConfig::from_json(c, "sigma"));  // trains with the spread targets
  const ModelBundle m = ModelBundle::load(dir_->path() / "sigma");
  CodeCache codes(*m.images);
  const auto eps = dataset::load_episodes(dir_->path() / "park");
  LossWeights spread;
  spread.action_bin_sigma = 2.0f;
  const double b = m.vocab.actions().config().bin_size;
  int checked = 0;
  for (const auto& s : dataset::planner_samples(eps[0])) {
    if (s.stop) continue;
    const auto one_hot = planner_sequence(m, codes, s, LossWeights{});
    const auto q = planner_sequence(m, codes, s, spread);
    EXPECT_EQ(q.tokens, one_hot.tokens) << "the spread changes the targets' weights, not the sequence";
    ASSERT_EQ(q.loss.restricted.size(), 3u);
    for (int d = 0; d < 3; ++d) {
      ASSERT_EQ(one_hot.loss.restricted[d].targets.size(), 1u);
      const auto& recorded = one_hot.loss.restricted[d].targets[0];
      const auto& t = q.loss.restricted[d].targets;
      ASSERT_GT(t.size(), 5u) << "dimension " << d;
      double total = 0, mean = 0, best = 0;
      int best_id = -1;
      for (const auto& x : t) {
        EXPECT_EQ(x.position, recorded.position);
        EXPECT_TRUE(m.vocab.action_dim(d).contains(x.target));
        EXPECT_GT(x.weight, 0.0f);
        total += x.weight;
        const auto bin = m.vocab.action_bin(x.target);
        mean += x.weight * (bin.negative ? -1 : 1) * (bin.index + 0.5) * b;  // the bin's centre
        if (x.weight > best) best = x.weight, best_id = x.target;
      }
      EXPECT_NEAR(total, 1.0, 1e-5);
      EXPECT_NEAR(mean, s.action[d], 0.6 * b) << "dimension " << d << ": the spread is centred on the recorded value";
      const auto peak = m.vocab.action_bin(best_id), rec = m.vocab.action_bin(recorded.target);
      EXPECT_LE(std::abs((peak.negative ? -1 : 1) * peak.index - (rec.negative ? -1 : 1) * rec.index), 1) << "dimension " << d;
    }
    ++checked;
  }
  EXPECT_GT(checked, 3);
  c["loss"] = {{"action_bin_sigma", -1.0}};
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "cfg.json: field 'loss.action_bin_sigma' must be a finite number >= 0");
}

// The pixel map's step: P learns from the image rows' gradient through the codes' pixels, and
// its change moves every image row by x[code] dP^T: codes with the same patch move alike, rows
// outside the image ids stay as they were.
TEST(ImagePixelMap, ItsChangeMovesCodesThatLookAlikeAlike) {
  const int hidden = 4, text = 3;
  worldmodel::Codebook codebook(5, 6);
  codebook << 0.1, 0.2, 0.3, 0.4, 0.5, 0.6,  //
      0.9, 0.8, 0.7, 0.6, 0.5, 0.4,          //
      0.1, 0.2, 0.3, 0.4, 0.5, 0.6,          // the same patch as code 0
      0.5, 0.5, 0.0, 0.0, 1.0, 1.0,          //
      0.3, 0.1, 0.4, 0.1, 0.5, 0.9;
  worldmodel::ParameterSet weights, grads;
  weights.declare("model.embed_tokens.weight", {text + 5, hidden});
  weights.allocate();
  grads = weights.zeros_like();
  for (std::size_t i = 0; i < weights.size(); ++i) weights.data()[i] = 0.01f * static_cast<float>(i % 7);
  for (std::size_t i = 0; i < grads.size(); ++i) grads.data()[i] = 0.1f * std::sin(static_cast<float>(i));
  worldmodel::AdamWConfig opt;
  opt.lr = 0.01f;
  opt.warmup_steps = 0;
  opt.weight_decay = 0.0f;
  ImagePixelMap map(codebook, {text, 5}, hidden, opt);
  const worldmodel::RowMatrix before = weights.matrix("model.embed_tokens.weight");
  map.step(grads, weights);
  const worldmodel::RowMatrix after = weights.matrix("model.embed_tokens.weight");
  EXPECT_EQ(after.topRows(text), before.topRows(text)) << "text rows are not image codes";
  const worldmodel::RowMatrix moved = after - before;
  EXPECT_LT((moved.row(text + 0) - moved.row(text + 2)).norm(), 1e-7) << "the same patch, the same change";
  EXPECT_GT(moved.row(text + 1).norm(), 1e-4);
  // P's first AdamW step is -lr * sign of its gradient, sum over codes of dL/dE[code] x[code]^T.
  const Eigen::RowVectorXf mean = codebook.colwise().mean();
  worldmodel::RowMatrix x = codebook.rowwise() - mean;
  x /= std::sqrt(x.squaredNorm() / 5.0);
  const worldmodel::RowMatrix g = grads.matrix("model.embed_tokens.weight").bottomRows(5).transpose() * x;
  const auto p = map.map().matrix("image_pixel_map");
  for (int r = 0; r < hidden; ++r)
    for (int c = 0; c < 6; ++c)
      if (std::abs(g(r, c)) > 1e-3) {
        EXPECT_NEAR(p(r, c), g(r, c) > 0 ? -0.01 : 0.01, 1e-4) << r << ", " << c;
      }
  EXPECT_LT((moved.bottomRows(5) - x * worldmodel::RowMatrix(p).transpose()).norm(), 1e-6) << "the rows move by x P^T (P started at 0)";
  EXPECT_THROW_WITH(ImagePixelMap(codebook, {text, 4}, hidden, opt), Error, "the codebook has 5 codes, the vocabulary 4 image tokens");
}

// Training with the map: a resumed run continues it exactly (P and its optimizer beside the
// checkpoint), the saved model is a plain model (the map folded into embed_tokens), and a resume
// that asks for the map from a checkpoint trained without it is refused naming the file.
TEST_F(TrainerTest, ThePixelMapTrainsResumesExactlyAndFoldsIntoTheModel) {
  auto c = config("pm_a", 4);
  c["image_pixel_map_lr"] = 0.003;
  train(TrainConfig::from_json(c, "pm_a"));
  EXPECT_TRUE(fs::exists(dir_->path() / "pm_a" / ImagePixelMap::kFile));
  auto k = c;
  k["out"] = (dir_->path() / "pm_b").string();
  struct Killed {};
  EXPECT_THROW(train(TrainConfig::from_json(k, "pm_b"), [](const TrainProgress& p) {
                 if (p.step == 3) throw Killed{};
               }),
               Killed);
  train(TrainConfig::from_json(k, "pm_b"));
  EXPECT_TRUE(same_bytes(dir_->path() / "pm_a" / "model.safetensors", dir_->path() / "pm_b" / "model.safetensors"));
  EXPECT_TRUE(same_bytes(dir_->path() / "pm_a" / ImagePixelMap::kFile, dir_->path() / "pm_b" / ImagePixelMap::kFile));
  auto plain = config("pm_c", 4);
  train(TrainConfig::from_json(plain, "pm_c"));
  EXPECT_FALSE(same_bytes(dir_->path() / "pm_a" / "model.safetensors", dir_->path() / "pm_c" / "model.safetensors")) << "the map changed training";
  const ModelBundle m = ModelBundle::load(dir_->path() / "pm_a");
  EXPECT_EQ(m.model->config().vocab_size, m.vocab.size());
  auto more = plain;
  more["steps"] = 6;
  more["image_pixel_map_lr"] = 0.003;
  EXPECT_THROW_WITH(train(TrainConfig::from_json(more, "pm_c")), Error, "image_pixel_map.safetensors is missing");
  c["image_pixel_map_lr"] = -1.0;
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "cfg.json: field 'image_pixel_map_lr' must be a finite number >= 0");
}

TEST(TrainerBatch, ThePlannerShareSpreadsTheWorldModelDrawsEvenly) {
  for (int b = 0; b < 64; ++b) EXPECT_EQ(is_world_draw(0.5, b), b % 2 == 1) << "0.5 is the two in turn, as before";
  int world = 0, run = 0, longest_run = 0;
  for (int b = 0; b < 16; ++b) {
    world += is_world_draw(0.75, b);
    run = is_world_draw(0.75, b) ? 0 : run + 1;
    longest_run = std::max(longest_run, run);
  }
  EXPECT_EQ(world, 4);
  EXPECT_EQ(longest_run, 3) << "three planner draws, then a world-model draw";
  for (double bad : {0.0, 1.0, -0.2, 1.5}) {
    nlohmann::json c = {{"data", {"d"}}, {"out", "o"}, {"planner_share", bad}};
    EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "cfg.json: field 'planner_share' must be above 0 and below 1");
  }
}

TEST_F(TrainerTest, AugmentedTrainingIsDeterministicResumableAndDiffersFromPlain) {
  auto augmented = [&](const std::string& out) {
    auto c = config(out, 4);
    c["augment"] = {{"subgoal_fraction", 0.6}, {"current_code_noise", 0.5}, {"noise_neighbours", 3}, {"stop_contrast", 0.5}};
    c["loss"] = {{"stop_vs_move", 2.0}};
    return c;
  };
  train(TrainConfig::from_json(augmented("aug1"), "aug1"));
  struct Killed {};
  EXPECT_THROW(train(TrainConfig::from_json(augmented("aug2"), "aug2"),
                     [](const TrainProgress& p) {
                       if (p.step == 3) throw Killed{};
                     }),
               Killed);
  train(TrainConfig::from_json(augmented("aug2"), "aug2"));
  EXPECT_TRUE(same_bytes(dir_->path() / "aug1" / "model.safetensors", dir_->path() / "aug2" / "model.safetensors"));
  train(TrainConfig::from_json(config("plain", 4), "plain"));
  EXPECT_FALSE(same_bytes(dir_->path() / "aug1" / "model.safetensors", dir_->path() / "plain" / "model.safetensors"));
  const auto saved = nlohmann::json::parse(test::read_bytes(dir_->path() / "aug1" / "train_config.json"));
  EXPECT_DOUBLE_EQ(saved.at("augment").at("subgoal_fraction").get<double>(), 0.6);
  EXPECT_EQ(saved.at("augment").at("noise_neighbours").get<int>(), 3);
  EXPECT_DOUBLE_EQ(saved.at("augment").at("stop_contrast").get<double>(), 0.5);
  EXPECT_DOUBLE_EQ(saved.at("loss").at("stop_vs_move").get<double>(), 2.0);
}

TEST_F(TrainerTest, CurrentOverrideReplacesOnlyTheCurrentObservation) {
  train(TrainConfig::from_json(config("ov", 1), "ov"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "ov");
  const auto eps = dataset::load_episodes(dir_->path() / "park");
  CodeCache codes(*m.images);
  const auto sample = dataset::planner_samples(eps[0], 1, 3)[1];
  const auto plain = planner_sequence(m, codes, sample, LossWeights{});
  CurrentOverride o{codes.codes(eps[0].frames[2])};
  for (int& c : o.codes) c = (c + 1) % 32;
  const auto changed = planner_sequence(m, codes, sample, LossWeights{}, false, o);
  ASSERT_EQ(plain.tokens.size(), changed.tokens.size());
  const auto span = action_prompt(m.vocab, m.text, m.prompt_template, prompt_inputs(codes, eps[0], 1, 3, 2)).current_span;
  for (std::size_t i = 0; i < plain.tokens.size(); ++i) {
    const bool in_current = static_cast<int>(i) >= span.offset && static_cast<int>(i) < span.offset + span.size;
    if (in_current) EXPECT_EQ(m.vocab.image_code(changed.tokens[i]), o.codes[i - span.offset]);
    else EXPECT_EQ(plain.tokens[i], changed.tokens[i]) << "position " << i;
  }
}

TEST_F(TrainerTest, StopThresholdIsAModelDecodingSetting) {
  train(TrainConfig::from_json(config("thr", 1), "thr"));
  const fs::path dir = dir_->path() / "thr";
  EXPECT_DOUBLE_EQ(ModelBundle::load(dir).decoding.stop_threshold, 0.5);
  auto settings = nlohmann::json::parse(test::read_bytes(dir / "uniwm.json"));
  auto write = [&](const nlohmann::json& j) { std::ofstream(dir / "uniwm.json") << j.dump(); };
  settings["decoding"] = {{"stop_threshold", 0.3}};
  write(settings);
  ModelBundle m = ModelBundle::load(dir);
  EXPECT_DOUBLE_EQ(m.decoding.stop_threshold, 0.3);
  m.save(dir_->path() / "thr2");
  EXPECT_DOUBLE_EQ(ModelBundle::load(dir_->path() / "thr2").decoding.stop_threshold, 0.3);
  settings["decoding"] = {{"stop_threshold", 1.5}};
  write(settings);
  EXPECT_THROW_WITH(ModelBundle::load(dir), Error, "decoding.stop_threshold");
  settings["decoding"] = {{"stop_treshold", 0.3}};
  write(settings);
  EXPECT_THROW_WITH(ModelBundle::load(dir), Error, "unknown field 'decoding.stop_treshold'");
  settings["decoding"] = {{"bin_choice", "median"}};
  write(settings);
  EXPECT_EQ(ModelBundle::load(dir).decoding.bins, worldmodel::BinChoice::Median);
  ModelBundle::load(dir).save(dir_->path() / "thr3");
  EXPECT_EQ(ModelBundle::load(dir_->path() / "thr3").decoding.bins, worldmodel::BinChoice::Median);
  settings["decoding"] = {{"bin_choice", "average"}};
  write(settings);
  EXPECT_THROW_WITH(ModelBundle::load(dir), Error, "decoding.bin_choice");
  settings["decoding"] = {{"image_code_choice", "nearest_mean"}};
  write(settings);
  EXPECT_EQ(ModelBundle::load(dir).decoding.codes, worldmodel::CodeChoice::NearestMean);
  ModelBundle::load(dir).save(dir_->path() / "thr4");
  EXPECT_EQ(ModelBundle::load(dir_->path() / "thr4").decoding.codes, worldmodel::CodeChoice::NearestMean);
  settings["decoding"] = {{"image_code_choice", "mean"}};
  write(settings);
  EXPECT_THROW_WITH(ModelBundle::load(dir), Error, "decoding.image_code_choice");
  settings.erase("decoding");  // folders written before the setting existed
  write(settings);
  EXPECT_DOUBLE_EQ(ModelBundle::load(dir).decoding.stop_threshold, 0.5);
  EXPECT_EQ(ModelBundle::load(dir).decoding.bins, worldmodel::BinChoice::Mode);
  EXPECT_EQ(ModelBundle::load(dir).decoding.codes, worldmodel::CodeChoice::Mode);
  // The step strategy: interleave when absent (as written before it existed), kept on save,
  // and an unknown value names the field.
  EXPECT_EQ(settings["step_strategy"], "interleave");
  settings.erase("step_strategy");
  write(settings);
  EXPECT_EQ(ModelBundle::load(dir).step_strategy, StepStrategy::Interleave);
  settings["step_strategy"] = "predict_both";
  write(settings);
  ModelBundle::load(dir).save(dir_->path() / "thr4");
  EXPECT_EQ(ModelBundle::load(dir_->path() / "thr4").step_strategy, StepStrategy::PredictBoth);
  settings["step_strategy"] = "both";
  write(settings);
  EXPECT_THROW_WITH(ModelBundle::load(dir), Error, "uniwm.json: field 'step_strategy' must be interleave or predict_both, not 'both'");
}

// Predict both: every sample is a planner sample, and a move's target is followed by the next
// observation's image codes under L_world; the model folder records the strategy. It cannot go
// with a single role or the direct policy.
TEST_F(TrainerTest, PredictBothSamplesCarryTheMoveAndTheNextView) {
  train(TrainConfig::from_json(config("both0", 1), "both0"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "both0");
  CodeCache codes(*m.images);
  const auto eps = dataset::load_episodes(dir_->path() / "park");
  const dataset::PlannerSample move{&eps[0], 0, eps[0].steps(), 1, false, eps[0].actions[1]};
  TrainingSequence seq = planner_sequence(m, codes, move, LossWeights{});
  const std::size_t plan_tokens = seq.tokens.size();
  const auto plan_loss = seq.loss;
  const worldmodel::RowMatrix distance = worldmodel::codebook_distances(m.images->codebook(), false);
  const std::vector<int>& next = codes.codes(eps[0].frames[2]);
  append_image_target(seq, m, next, distance, LossWeights{});
  ASSERT_EQ(seq.tokens.size(), plan_tokens + next.size() + 2);
  EXPECT_EQ(seq.tokens[plan_tokens], m.vocab.begin_image());
  EXPECT_EQ(seq.tokens.back(), m.vocab.end_image());
  EXPECT_EQ(seq.loss.restricted.size(), plan_loss.restricted.size()) << "the move's terms stay";
  ASSERT_EQ(seq.loss.codebook.size(), 1u);
  ASSERT_EQ(seq.loss.codebook[0].targets.size(), next.size());
  for (std::size_t i = 0; i < next.size(); ++i) {
    const auto& t = seq.loss.codebook[0].targets[i];
    EXPECT_EQ(t.position, static_cast<int>(plan_tokens + i)) << "code " << i << " is predicted from the token before it";
    EXPECT_EQ(t.target, m.vocab.image_token(next[i]));
    EXPECT_EQ(seq.tokens[plan_tokens + 1 + i], t.target);
  }
  // With image_code_ce, the same targets also carry a cross-entropy over the image codes alone.
  LossWeights ce;
  ce.image_code_ce = 0.5f;
  TrainingSequence with_ce = planner_sequence(m, codes, move, LossWeights{});
  append_image_target(with_ce, m, next, distance, ce);
  ASSERT_EQ(with_ce.loss.restricted.size(), plan_loss.restricted.size() + 1);
  const auto& image_ce = with_ce.loss.restricted.back();
  EXPECT_EQ(image_ce.ids.offset, m.vocab.image().offset);
  EXPECT_EQ(image_ce.ids.size, m.vocab.image().size);
  EXPECT_FLOAT_EQ(image_ce.scale, 0.5f);
  ASSERT_EQ(image_ce.targets.size(), next.size());
  for (std::size_t i = 0; i < next.size(); ++i) {
    EXPECT_EQ(image_ce.targets[i].position, seq.loss.codebook[0].targets[i].position);
    EXPECT_EQ(image_ce.targets[i].target, seq.loss.codebook[0].targets[i].target);
  }
  EXPECT_EQ(with_ce.tokens, seq.tokens) << "the loss changes, not the sequence";

  auto c = config("both", 3);
  c["step_strategy"] = "predict_both";
  std::vector<TrainProgress> seen;
  train(TrainConfig::from_json(c, "both"), [&](const TrainProgress& p) { seen.push_back(p); });
  ASSERT_EQ(seen.size(), 3u);
  for (const auto& p : seen) {
    EXPECT_GT(p.plan_loss, 0.0);
    EXPECT_GT(p.world_loss, 0.0) << "moves carry the next view";
  }
  EXPECT_EQ(ModelBundle::load(dir_->path() / "both").step_strategy, StepStrategy::PredictBoth);
  EXPECT_EQ(nlohmann::json::parse(test::read_bytes(dir_->path() / "both" / "train_config.json"))["step_strategy"], "predict_both");
  c["roles"] = "planner";
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "cfg.json: field 'step_strategy' predict_both");
  c.erase("roles");
  c["planner_only"] = true;
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "cannot go with 'planner_only'");
  c.erase("planner_only");
  c["step_strategy"] = "alternate";
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "cfg.json: field 'step_strategy' must be interleave or predict_both");
}

// planner_outcome: interleave's planner samples carry the next view as predict both's do, and the
// world-model samples stay.
TEST_F(TrainerTest, PlannerOutcomeAddsTheNextViewToInterleavesMoves) {
  train(TrainConfig::from_json(config("outcome0", 1), "outcome0"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "outcome0");
  const auto eps = dataset::load_episodes(dir_->path() / "park");
  auto with_outcome = [&](bool outcome) {
    auto j = config("outcome", 2);
    j["planner_outcome"] = outcome;
    return TrainConfig::from_json(j, "outcome");
  };
  auto count = [&](const TrainConfig& c, bool world, int* ending_in_a_view) {
    SampleStream stream(c, m, eps);
    int with_image = 0;
    for (long k = 0; k < 40; k += 2) {
      const TrainingSequence seq = stream.next(k, world);
      if (seq.loss.codebook.empty()) continue;
      ++with_image;
      *ending_in_a_view += seq.tokens.back() == m.vocab.end_image();
    }
    return with_image;
  };
  int ending = 0;
  EXPECT_EQ(count(with_outcome(false), false, &ending), 0) << "interleave's planner samples carry no view";
  const int moves_with_view = count(with_outcome(true), false, &ending);
  EXPECT_GT(moves_with_view, 10) << "most of 20 planner samples are moves";
  EXPECT_EQ(ending, moves_with_view) << "the next view closes the sample";
  ending = 0;
  EXPECT_EQ(count(with_outcome(true), true, &ending), 20) << "the world-model samples stay";

  const TrainConfig c = with_outcome(true);
  train(c);
  EXPECT_EQ(nlohmann::json::parse(test::read_bytes(dir_->path() / "outcome" / "train_config.json"))["planner_outcome"], true);
  EXPECT_EQ(ModelBundle::load(dir_->path() / "outcome").step_strategy, StepStrategy::Interleave) << "the rollout is unchanged";
  auto j = config("outcome", 2);
  j["planner_outcome"] = true;
  j["step_strategy"] = "predict_both";
  EXPECT_THROW_WITH(TrainConfig::from_json(j, "cfg.json"), Error, "cfg.json: field 'planner_outcome'");
  j.erase("step_strategy");
  j["planner_only"] = true;
  EXPECT_THROW_WITH(TrainConfig::from_json(j, "cfg.json"), Error, "cannot go with 'step_strategy' interleave, 'planner_only'");
}

// planner_outcome_at_goal false: the move onto the goal carries no outcome (it would be the goal's
// own view, from the prompt), every other move still does. With every planner draw a Stop
// contrast, each draw is the goal's Stop or the move onto it, so none carries a view.
TEST_F(TrainerTest, PlannerOutcomeOffTheGoalDropsOnlyTheMoveOntoTheGoal) {
  train(TrainConfig::from_json(config("off_goal0", 1), "off_goal0"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "off_goal0");
  const auto eps = dataset::load_episodes(dir_->path() / "park");
  auto stream_config = [&](bool at_goal, double stop_contrast) {
    auto j = config("off_goal", 2);
    j["planner_outcome"] = true;
    j["planner_outcome_at_goal"] = at_goal;
    j["augment"] = {{"stop_contrast", stop_contrast}};
    return TrainConfig::from_json(j, "off_goal");
  };
  // Planner draws that end in a view, of the first `draws`.
  auto views = [&](const TrainConfig& c, long draws) {
    SampleStream stream(c, m, eps);
    int with_view = 0;
    for (long k = 0; k < 2 * draws; k += 2) with_view += !stream.next(k, false).loss.codebook.empty();
    return with_view;
  };
  EXPECT_GT(views(stream_config(true, 1.0), 40), 5) << "the moves onto the goal carry the goal's view by default";
  EXPECT_EQ(views(stream_config(false, 1.0), 40), 0) << "no move onto the goal carries a view";
  const int all_views = views(stream_config(true, 0.0), 400), off_goal_views = views(stream_config(false, 0.0), 400);
  EXPECT_GT(off_goal_views, 200) << "the other moves keep their outcome";
  EXPECT_LT(off_goal_views, all_views) << "a trajectory's own last move drops its view too";
  auto saved = config("x", 1);
  saved["planner_outcome"] = true;
  saved["planner_outcome_at_goal"] = false;
  EXPECT_EQ(TrainConfig::from_json(saved, "x").to_json()["planner_outcome_at_goal"], false);
  auto j = config("x", 1);
  j["planner_outcome_at_goal"] = false;
  EXPECT_THROW_WITH(TrainConfig::from_json(j, "cfg.json"), Error, "cfg.json: field 'planner_outcome_at_goal' is false but 'planner_outcome' is off");
}

// world_target_at_goal false: no world-model draw's target is the goal's view (the one a copy of
// the prompt gets right); with the default some are, in the whole trajectories and sub-segments.
TEST_F(TrainerTest, WorldTargetOffTheGoalLeavesNoTargetThatThePromptHolds) {
  train(TrainConfig::from_json(config("goal_free0", 1), "goal_free0"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "goal_free0");
  const auto eps = dataset::load_episodes(dir_->path() / "park");
  auto stream_config = [&](bool at_goal) {
    auto j = config("goal_free", 2);
    j["world_target_at_goal"] = at_goal;
    j["augment"] = {{"subgoal_fraction", 0.5}};
    return TrainConfig::from_json(j, "goal_free");
  };
  // The image blocks of a sequence, begin- and end-of-image markers excluded.
  auto images = [&](const std::vector<int>& tokens) {
    std::vector<std::vector<int>> blocks;
    for (std::size_t i = 0; i < tokens.size(); ++i)
      if (tokens[i] == m.vocab.begin_image()) {
        blocks.emplace_back();
        for (++i; i < tokens.size() && tokens[i] != m.vocab.end_image(); ++i) blocks.back().push_back(tokens[i]);
      }
    return blocks;
  };
  // World-model draws, of 300, whose target (the last image) repeats an image of the prompt.
  auto copies = [&](const TrainConfig& c) {
    SampleStream stream(c, m, eps);
    int n = 0;
    for (long k = 1; k < 600; k += 2) {
      const auto blocks = images(stream.next(k, true).tokens);
      EXPECT_GE(blocks.size(), 2u);
      n += std::find(blocks.begin(), blocks.end() - 1, blocks.back()) != blocks.end() - 1;
    }
    return n;
  };
  EXPECT_GT(copies(stream_config(true)), 10) << "the steps onto the goal train by default";
  EXPECT_EQ(copies(stream_config(false)), 0) << "no target is an image of the prompt";
  EXPECT_EQ(stream_config(false).to_json()["world_target_at_goal"], false);
  auto j = config("x", 1);
  j["world_target_at_goal"] = false;
  j["planner_only"] = true;
  EXPECT_THROW_WITH(TrainConfig::from_json(j, "cfg.json"), Error,
                    "cfg.json: field 'world_target_at_goal' is false but this config trains no world-model samples (step_strategy interleave, roles both, planner_only)");
}

// loss.changed_code_weight weighs a world-model target code that differs from the current view's
// code at its position, in L_world and the image codes' cross-entropy alike; repeated codes keep 1.
TEST_F(TrainerTest, ChangedCodesWeighMoreInTheWorldModelsLoss) {
  train(TrainConfig::from_json(config("changed", 1), "changed"));
  const ModelBundle m = ModelBundle::load(dir_->path() / "changed");
  CodeCache codes(*m.images);
  const auto eps = dataset::load_episodes(dir_->path() / "park");
  const worldmodel::RowMatrix distance = worldmodel::codebook_distances(m.images->codebook(), false);
  const dataset::WorldModelSample s{&eps[0], 0, eps[0].steps(), 1, 2, eps[0].actions[1]};
  const std::vector<int>& current = codes.codes(eps[0].frames[1]);
  std::vector<int> override_codes = current;
  const std::vector<int>& next = codes.codes(eps[0].frames[2]);
  override_codes[0] = next[0];  // an override that already shows the next view's first code
  override_codes[1] = (next[1] + 1) % m.images->codebook_size();
  LossWeights w;
  w.image_code_ce = 1.0f;
  w.changed_code_weight = 3.0f;
  int changed = 0, kept = 0;
  for (const CurrentOverride& o : {CurrentOverride{}, CurrentOverride{override_codes}}) {
    const TrainingSequence seq = world_sequence(m, codes, s, distance, w, o);
    const std::vector<int>& cur = o.codes.empty() ? current : o.codes;
    ASSERT_EQ(seq.loss.codebook.size(), 1u);
    ASSERT_EQ(seq.loss.restricted.size(), 1u);
    for (std::size_t i = 0; i < next.size(); ++i) {
      const float expected = cur[i] != next[i] ? 3.0f : 1.0f;
      (expected > 1.0f ? changed : kept) += 1;
      EXPECT_FLOAT_EQ(seq.loss.codebook[0].targets[i].weight, expected) << "code " << i;
      EXPECT_FLOAT_EQ(seq.loss.restricted[0].targets[i].weight, expected) << "code " << i;
    }
  }
  EXPECT_GT(changed, 0);
  EXPECT_GT(kept, 0) << "the override's first code repeats the next view's";
  for (float bad : {0.0f, -1.0f}) {
    auto c = config("changed-bad", 1);
    c["loss"] = {{"changed_code_weight", bad}};
    EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "loss.changed_code_weight");
  }
}

// The simulator views a perturbation renders come from the trajectory's own world: from the
// recorded pose they are the recorded frame, pixel for pixel.
TEST_F(TrainerTest, SimViewsRenderTheRecordedFrameAtTheRecordedPose) {
  SimViews views({(dir_->path() / "park").string(), (dir_->path() / "nothing").string()});
  const auto eps = dataset::load_episodes(dir_->path() / "park");
  ASSERT_FALSE(eps.empty());
  for (const auto& e : {eps.front(), eps.back()}) {
    ASSERT_TRUE(views.covers(e));
    for (int t : {0, e.steps()}) {
      const auto& p = e.poses[static_cast<std::size_t>(t)];
      const sim::CameraPose at{p.x * e.step_length, p.y * e.step_length, p.yaw};
      const auto view = views.render(e, at, at);
      ASSERT_TRUE(view.has_value());
      const cv::Mat recorded = cv::imread(e.frames[static_cast<std::size_t>(t)].string(), cv::IMREAD_COLOR);
      ASSERT_EQ(view->size(), recorded.size());
      EXPECT_EQ(cv::norm(*view, recorded, cv::NORM_INF), 0.0) << e.trajectory << " frame " << t;
    }
  }
  dataset::Episode foreign = eps.front();
  foreign.dataset = "elsewhere";
  EXPECT_FALSE(views.covers(foreign));
  EXPECT_THROW_WITH(views.render(foreign, {}, {}), Error, "not a generated one");
  EXPECT_THROW_WITH(trajectory_index("no-index"), Error, "no-index");
}

TEST_F(TrainerTest, PosePerturbedTrainingIsDeterministic) {
  auto perturbed = [&](const std::string& out) {
    auto c = config(out, 3);
    c["augment"] = {{"pose_perturbation", 1.0}, {"perturb_position", 0.3}, {"perturb_yaw", 0.2}};
    return c;
  };
  train(TrainConfig::from_json(perturbed("pp1"), "pp1"));
  train(TrainConfig::from_json(perturbed("pp2"), "pp2"));
  EXPECT_TRUE(same_bytes(dir_->path() / "pp1" / "model.safetensors", dir_->path() / "pp2" / "model.safetensors"));
  train(TrainConfig::from_json(config("pp0", 3), "pp0"));
  EXPECT_FALSE(same_bytes(dir_->path() / "pp1" / "model.safetensors", dir_->path() / "pp0" / "model.safetensors"));
  EXPECT_THROW_WITH(Augmentation::from_json({{"pose_perturbation", 2.0}}, "cfg.json"), Error, "augment.pose_perturbation");
  EXPECT_THROW_WITH(Augmentation::from_json({{"perturb_yaw", -1.0}}, "cfg.json"), Error, "augment.perturb_yaw");
}

// image_embeddings "codebook": the new model's image rows start from the codebook, so after a
// step the distances between rows still follow the distances between patches (with "random"
// they do not: the correlation is near 0).
double row_distance_correlation(const ModelBundle& m) {
  const auto& book = m.images->codebook();
  const auto embed = m.model->weights().tensor("model.embed_tokens.weight");
  const int h = m.model->config().hidden_size;
  auto row = [&](Eigen::Index code) {
    return Eigen::Map<const Eigen::VectorXf>(embed.data() + static_cast<std::size_t>(m.vocab.image_token(static_cast<int>(code))) * h, h);
  };
  Eigen::VectorXd patch(book.rows() - 1), embedding(book.rows() - 1);
  for (Eigen::Index k = 1; k < book.rows(); ++k) {
    patch(k - 1) = (book.row(k) - book.row(0)).norm();
    embedding(k - 1) = (row(k) - row(0)).norm();
  }
  patch.array() -= patch.mean();
  embedding.array() -= embedding.mean();
  return patch.dot(embedding) / (patch.norm() * embedding.norm());
}

TEST_F(TrainerTest, CodebookImageEmbeddingsStartCodesThatLookAlikeAlike) {
  auto c = config("cbe", 1);
  c["image_embeddings"] = "codebook";
  train(TrainConfig::from_json(c, "cbe"));
  EXPECT_EQ(nlohmann::json::parse(test::read_bytes(dir_->path() / "cbe" / "train_config.json")).at("image_embeddings"), "codebook");
  EXPECT_GT(row_distance_correlation(ModelBundle::load(dir_->path() / "cbe")), 0.8);
  train(TrainConfig::from_json(config("rnd", 1), "rnd"));
  EXPECT_LT(std::abs(row_distance_correlation(ModelBundle::load(dir_->path() / "rnd"))), 0.5);
}

TEST_F(TrainerTest, BadConfigsFailBeforeAnyWork) {
  auto c = config("f", 1);
  c["stepz"] = 3;
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "unknown field 'stepz'");
  c = config("f", 1);
  c["loss"] = {{"stop_vs_mvoe", 1.0}};
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "unknown field 'loss.stop_vs_mvoe'");
  // Every config object rejects typos the same way (these three once accepted them).
  for (const auto& [object, typo] : std::vector<std::pair<std::string, std::string>>{{"optimizer", "learning_rate"}, {"tokenizer", "codebook"}, {"lora", "rnak"}}) {
    c = config("f", 1);
    c[object] = {{typo, 1}};
    if (object == "lora") c["init_from"] = "base";
    EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "unknown field '" + object + "." + typo + "'");
  }
  c = config("f", 1);
  c["roles"] = "world";
  c["planner_only"] = true;
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "planner_only");
  c = config("f", 1);
  c["data"] = {(dir_->path() / "nothing").string()};
  EXPECT_THROW_WITH(train(TrainConfig::from_json(c, "cfg.json")), Error, "not a dataset folder");
  c = config("f", 1);
  c["model"].erase("hidden_size");
  EXPECT_THROW_WITH(train(TrainConfig::from_json(c, "cfg.json")), Error, "'model.hidden_size' is missing");
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json").new_model_config(300), Error, "'model.hidden_size' is missing");
  EXPECT_EQ(TrainConfig::from_json(config("f", 1), "cfg.json").new_model_config(300).vocab_size, 300);
  EXPECT_THROW_WITH(TrainConfig::read(dir_->path() / "no_such.json"), Error, "no_such.json");
  {
    std::ofstream(dir_->path() / "typo.json") << R"({"data": ["d"], "out": "o", "stpes": 3})";
    EXPECT_THROW_WITH(TrainConfig::read(dir_->path() / "typo.json"), Error, "typo.json: unknown field 'stpes'");
  }
  c = config("f", 1);
  c["lora"] = {{"rank", 2}};
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "init_from");
  c = config("f", 1);
  c["loss"] = {{"lateral_sign", -2.0}};
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "cfg.json: field 'loss.lateral_sign' must be a finite number >= 0");
  c["loss"] = {{"image_code_ce", -1.0}};
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "cfg.json: field 'loss.image_code_ce' must be a finite number >= 0");
  c = config("f", 1);
  c["image_embeddings"] = "pixels";
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "cfg.json: field 'image_embeddings' must be random or codebook, got 'pixels'");
  c = config("f", 1);
  c["image_embeddings"] = "codebook";
  c["init_from"] = "base";
  EXPECT_THROW_WITH(TrainConfig::from_json(c, "cfg.json"), Error, "cannot go with 'init_from' base");
  EXPECT_THROW_WITH(ModelBundle::load(dir_->path() / "corridor"), Error, "model file 'config.json' is missing");
}

TEST_F(TrainerTest, LoraFineTuningExportsAMergedModel) {
  train(TrainConfig::from_json(config("base", 2), "base"));
  auto c = config("lora", 3);
  c["init_from"] = (dir_->path() / "base").string();
  c["lora"] = {{"rank", 2}, {"alpha", 4.0}};
  c["optimizer"] = {{"lr", 0.01}};
  train(TrainConfig::from_json(c, "lora"));
  EXPECT_TRUE(fs::exists(dir_->path() / "lora" / "adapter_model.safetensors"));
  EXPECT_TRUE(fs::exists(dir_->path() / "lora" / "adapter_config.json"));
  {
    // The adapter, in PEFT's layout, applied to the base model gives the exported merged model.
    worldmodel::Model merged = worldmodel::Model::load(dir_->path() / "base");
    worldmodel::PeftAdapter::load(dir_->path() / "lora", merged.config()).apply_to(merged, true);
    const worldmodel::Model exported = worldmodel::Model::load(dir_->path() / "lora");
    const auto a = merged.weights().matrix("model.layers.1.self_attn.v_proj.weight");
    const auto b = exported.weights().matrix("model.layers.1.self_attn.v_proj.weight");
    EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-6);
  }
  const ModelBundle base = ModelBundle::load(dir_->path() / "base"), tuned = ModelBundle::load(dir_->path() / "lora");
  // Only the adapted projections changed.
  const auto& bw = base.model->weights();
  const auto& tw = tuned.model->weights();
  EXPECT_FALSE(std::equal(bw.tensor("model.layers.0.self_attn.q_proj.weight").begin(), bw.tensor("model.layers.0.self_attn.q_proj.weight").end(),
                          tw.tensor("model.layers.0.self_attn.q_proj.weight").begin()));
  EXPECT_TRUE(std::equal(bw.tensor("model.layers.0.mlp.up_proj.weight").begin(), bw.tensor("model.layers.0.mlp.up_proj.weight").end(),
                         tw.tensor("model.layers.0.mlp.up_proj.weight").begin()));
}

}  // namespace
}  // namespace uniwm::planner

namespace uniwm::planner {
namespace {

// Benchmark v2 trains on the tasks it is evaluated on: each trajectory cut into tasks of the
// dataset's length, a trajectory's tasks all on one side of the split.
TEST(TrainerSplit, AV2DatasetIsCutIntoItsTasksAndSplitByTrajectory) {
  test::TempDir dir;
  sim::GenerateConfig g;
  g.benchmark = 2;
  g.style = sim::Style::Office;
  g.trajectories = 6;
  g.seed = 4;
  sim::generate_dataset(g, dir / "office");
  const std::vector<std::string> data = {(dir / "office").string()};
  const auto train = split_episodes(data, 0.5, 0, false), test = split_episodes(data, 0.5, 0, true);
  std::set<std::string> train_names, test_names;
  int steps = 0;
  for (const auto* side : {&train, &test})
    for (const auto& e : *side) {
      EXPECT_LE(e.steps(), 10) << e.trajectory;
      (side == &train ? train_names : test_names).insert(e.trajectory);
      steps += e.steps();
    }
  ASSERT_FALSE(train_names.empty());
  ASSERT_FALSE(test_names.empty());
  for (const auto& n : train_names) EXPECT_EQ(test_names.count(n), 0u) << n;
  int whole = 0;
  for (const auto& e : dataset::load_episodes(dir / "office")) whole += e.steps();
  EXPECT_GT(train.size() + test.size(), 6u);
  EXPECT_LE(steps, whole);
  EXPECT_GE(steps, whole - 6 * 2);  // only a last stretch under 3 steps per trajectory is no task
}

}  // namespace
}  // namespace uniwm::planner
