#pragma once
// The paper's Algorithm 1, step for step: reset the intra-step memory, extract the current
// observation's K/V, fuse with the cross-step memory, predict the action under memory-augmented
// attention, imagine the next observation with the same fused memory, append the intra-step
// memory to the cross-step bank; until Stop or the step limit. Poses integrate from the start
// pose in the robot frame.
#include <functional>
#include <optional>
#include <vector>

#include "dataset/preprocess.h"
#include "planner/interfaces.h"
#include "planner/step_strategy.h"
#include "worldmodel/bpe_tokenizer.h"
#include "worldmodel/image_tokenizer.h"
#include "worldmodel/prompt.h"

namespace uniwm::planner {

enum class MemoryMode { None, Intra, IntraCross };
MemoryMode parse_memory_mode(const std::string& name);  // none, intra, intra+cross
std::string memory_mode_name(MemoryMode mode);

struct RolloutConfig {
  int max_steps = 10;
  MemoryMode memory = MemoryMode::IntraCross;
  // The memory's settings whole (layers, top-k, gamma, scaling, current-span queries): the
  // store that fuses must use the same ones (a remote store's are checked on every fuse).
  memory::MemoryConfig memory_config;
  worldmodel::DecodingSettings decoding;  // sent with every generate request
  // The image substep's settings when they differ (the official code samples images at
  // temperature 0.7, top-p 0.9, actions with the library defaults).
  std::optional<worldmodel::DecodingSettings> image_decoding;
  bool imagine = true;                    // false: the direct policy (the current observation stays the start)
  // Interleave: the image substep gets its own visualization prompt with the action. Predict
  // both: it continues the action prompt right after the predicted move (the model must have
  // been trained that way: ModelBundle::step_strategy).
  StepStrategy step_strategy = StepStrategy::Interleave;
  // The episode's prompts share their instruction, start and goal: the backbone may reuse their
  // K/V across steps and substeps (Backbone::use_prefix_handle); the outputs are the same either way.
  bool reuse_prefixes = true;
  std::function<void(int step, const struct RolloutStep&)> on_step;  // observer, after each step
};

struct RolloutInputs {
  std::vector<int> start, goal;  // image codes
  dataset::Pose2 start_pose;     // normalised units
  std::uint64_t episode = 0;
  std::string dataset;           // the official prompt's action ranges by dataset name
  // Closed loop: called with each predicted action (normalised), returns the real next
  // observation's codes; empty: the loop feeds back its own imagination (open loop).
  std::function<std::vector<int>(const Eigen::Vector3d&)> execute;
};

struct RolloutStep {
  bool stop = false;
  Eigen::Vector3d action = Eigen::Vector3d::Zero();
  dataset::Pose2 pose;           // after the action
  std::vector<int> imagined;     // next observation's codes (when imagining)
  double seconds = 0;
  bool view_failed = false;      // the image substep opened no image (the official GENERATION_FAILED)
};

struct RolloutResult {
  std::vector<RolloutStep> steps;
  std::vector<dataset::Pose2> poses;  // start pose, then one per executed action
  bool stopped = false;
  bool view_failed = false;  // open loop: it ended because a step imagined no view
};

struct RolloutContext {
  const worldmodel::Vocabulary& vocab;
  const worldmodel::BpeTokenizer& text;
  worldmodel::PromptTemplate prompt_template;
  // The official template needs it: its code re-reads every view through the tokenizer before
  // the view becomes the current one (ImageTokenizer::reencode).
  const worldmodel::ImageTokenizer* images = nullptr;
  // Which view the image substep imagines from (the model's ModelBundle::world_anchor).
  WorldAnchor world_anchor = WorldAnchor::CurrentView;
};

// The tokens the image substep continues from, for a move given as bins: the visualization
// prompt (interleave), or the action prompt followed by the move's bin tokens (predict both).
// A start-view anchored model's visualization prompt shows the start view as the current one.
worldmodel::Prompt image_prompt(const RolloutContext& ctx, StepStrategy strategy, const worldmodel::PromptInputs& in,
                              std::span<const worldmodel::ActionBin> bins);

// The move that an action substep's tokens say, nullopt for Stop: one bin token per dimension
// (this project's templates), or the official model's text read as its navigation code reads
// it ("Stop", or the bins in "Move by dx: <..>, dy: <..>, dyaw: <..>"; a zero move stops).
std::optional<std::vector<worldmodel::ActionBin>> read_action(const RolloutContext& ctx, std::span<const int> action_tokens);

// The codes of the image in an image substep's output: after its <boi>, closed by <eoi>; nullopt
// when the output opened no image (the official generation may write text only). Throws for an
// image cut short or of another length than `image_tokens`.
std::optional<std::vector<int>> read_view(const worldmodel::Vocabulary& vocab, std::span<const int> output, int image_tokens);

// A view as the official code reads it before it becomes the current one: re-encoded `times`
// times through ctx.images (the start once, an imagined view twice); other templates read it as it is.
std::vector<int> reread_view(const RolloutContext& ctx, std::vector<int> codes, int times);

RolloutResult rollout(const RolloutContext& ctx, Backbone& backbone, MemoryStore& memory, const RolloutInputs& in,
                      const RolloutConfig& config);

}  // namespace uniwm::planner
