#pragma once
// Planner and world-model samples as token sequences with their loss terms:
// L_plan = per action dimension, cross-entropy with the softmax restricted to that
// dimension's bins (averaged over the dimensions), or plain cross-entropy on Stop;
// L_world = expected codebook distance over the image-code logits of the next frame (Eq. 6).
#include <filesystem>
#include <optional>
#include <map>
#include <vector>

#include "dataset/preprocess.h"
#include "planner/model_bundle.h"
#include "worldmodel/losses.h"

namespace uniwm::planner {

// Image codes of frames, encoded once and kept.
class CodeCache {
 public:
  explicit CodeCache(const worldmodel::ImageTokenizer& tokenizer) : tokenizer_(tokenizer) {}
  const std::vector<int>& codes(const std::filesystem::path& frame);
  std::size_t size() const { return cache_.size(); }

 private:
  const worldmodel::ImageTokenizer& tokenizer_;
  std::map<std::filesystem::path, std::vector<int>> cache_;
};

struct LossWeights {
  float plan = 1.0f;
  float world = 1.0f;
  float label_smoothing = 0.0f;  // the published code's ablation option (0.1 there)
  // Weight of the full-vocabulary cross-entropy on the first action token of move samples,
  // which decides Stop against moving (0: the paper's L_plan only).
  float stop_decision = 1.0f;
  // Weight of the binary Stop-versus-move decision (Stop's share of the mass of Stop and the
  // first dimension's bins, what the decoder compares) on every planner sample (0: off).
  float stop_vs_move = 0.0f;
  // Weight of the binary turn-direction decision on move samples that turn by more than
  // turn_threshold radians: the share of the last dimension's positive bins against its
  // negative ones (0: off). The bin cross-entropy spreads a turn over dozens of 0.01-wide bins,
  // so which way to turn is a small part of its loss; this term makes it the whole of one.
  float turn_sign = 0.0f;
  float turn_threshold = 0.1f;
  // The same decision on the lateral dimension (dy, decoded before dyaw, which follows it), on
  // move samples whose |dy| exceeds lateral_threshold step lengths: dy is where the side of a
  // turn is chosen.
  float lateral_sign = 0.0f;
  float lateral_threshold = 0.02f;
  // Weight of the next-token cross-entropy on the target image codes (softmax over the image
  // codes), beside L_world. The published code trains every label token with cross-entropy and
  // adds L_world on top; L_world alone (the expected codebook distance) is lowest for a
  // distribution on the few codes nearest every other, so greedy decoding imagines views of
  // four or five distinct codes that share almost none with the real next view
  // (docs/RESULTS.md, session 20). 0: L_world only, as the models before session 20 trained.
  float image_code_ce = 0.0f;
  // Weight, inside L_world and the image codes' cross-entropy, of a world-model target code that
  // differs from the current view's code at its position, against 1 for one that repeats it.
  // About a third of the codes repeat from one real view to the next, and a world model whose
  // every target weighs the same learns to copy: its open-loop rollouts stand still
  // (docs/RESULTS.md, session 21). 1: every code alike, as every model before.
  float changed_code_weight = 1.0f;
  // Standard deviation, in bins, of the Gaussian that spreads each action dimension's target
  // over its neighbouring bins (the "HL-Gauss" form of classification as regression: each bin
  // gets the Gaussian's mass over its interval). One-hot bins of 0.01 teach the order of the
  // bins nowhere, so every bin learns from its own samples alone, and the planner's expected
  // dyaw stayed as far from the recorded one as always going straight (docs/RESULTS.md,
  // session 24). 0: one-hot, as every model before.
  float action_bin_sigma = 0.0f;
};

struct TrainingSequence {
  std::vector<int> tokens;
  worldmodel::LossSpec loss;
  bool planner = true;
};

worldmodel::PromptInputs prompt_inputs(CodeCache& codes, const dataset::Episode& e, int start, int goal, int current);

// Codes of the current observation to use instead of the real frame's (see augmentation.h);
// empty: the real frame.
struct CurrentOverride {
  std::vector<int> codes;
  std::optional<worldmodel::PosePrompt> pose;  // where that view is seen from, when not the recorded pose
};

// direct_policy: the baseline without imagination, whose current observation stays the start.
TrainingSequence planner_sequence(const ModelBundle& m, CodeCache& codes, const dataset::PlannerSample& s,
                                  const LossWeights& w, bool direct_policy = false, const CurrentOverride& current = {});
// Appends begin-of-image, the codes and end-of-image to seq, with the codebook-distance loss
// (L_world) on the codes: the world-model target, after a visualization prompt or, predicting
// both, right after the move.
// `current`: the current view's codes, to weigh the codes that change (LossWeights::changed_code_weight).
void append_image_target(TrainingSequence& seq, const ModelBundle& m, std::span<const int> codes,
                         const worldmodel::RowMatrix& distance, const LossWeights& w, std::span<const int> current = {});
// The world-model sample: its visualization prompt (the current view replaced by `current`'s, or
// by the start view for a start-view anchored model) and the next view as the target.
TrainingSequence world_sequence(const ModelBundle& m, CodeCache& codes, const dataset::WorldModelSample& s,
                                const worldmodel::RowMatrix& distance, const LossWeights& w, const CurrentOverride& current = {});

}  // namespace uniwm::planner
