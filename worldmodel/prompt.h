#pragma once
// Token sequences of the two roles, in the paper's input order. Each image is wrapped in
// begin-/end-of-image tokens; the codes of the current observation (the third image) form the
// span whose K/V the intra-step memory stores. Two templates: a compact one for models trained
// from scratch, and the paper's full instruction text for an Anole-compatible model.
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "worldmodel/bpe_tokenizer.h"
#include "worldmodel/vocabulary.h"

namespace uniwm::worldmodel {

// Official: the authors' code's exact texts and image markers on a Hugging Face Anole folder
// (official_prompt.h); the current span is the third image with its two markers.
// CompactPose: the compact template with the pose slot holding the current pose in the start's
// frame (recorded in training, dead-reckoned from the actions taken in a rollout) instead of the
// start pose. A deviation from the paper: open loop, a view imagined from the last imagined one
// cannot show a turn smaller than a code (docs/RESULTS.md, session 34), so the planner is told
// how far it has turned and moved.
enum class PromptTemplate { Compact, Paper, Official, CompactPose };
std::string to_string(PromptTemplate t);
PromptTemplate parse_prompt_template(const std::string& name);
// Compact or CompactPose: the same words.
bool is_compact(PromptTemplate t);

struct PosePrompt {
  double x = 0, y = 0, yaw = 0;
};

// What both roles see: the three observations as image codes (0..K-1) and the start pose.
struct PromptInputs {
  std::span<const int> start, goal, current;
  PosePrompt start_pose;
  std::string dataset;  // the official template's action ranges (official::ranges_for); empty: the defaults
  std::optional<PosePrompt> current_pose;  // where the current view is seen from; CompactPose needs it
};

// The pose a template's prompt shows: the start pose, or for CompactPose the current pose in the
// start's frame (x ahead, y to the left, yaw counter-clockwise).
PosePrompt prompt_pose(const PromptInputs& in, PromptTemplate t);

struct Prompt {
  std::vector<int> tokens;
  Segment current_span;  // positions of the current observation's codes
};

// Appends text, specials, images and action bins in the unified id space.
class PromptBuilder {
 public:
  PromptBuilder(const Vocabulary& vocab, const BpeTokenizer& text) : vocab_(vocab), text_(text) {}
  PromptBuilder& special(int id);
  PromptBuilder& text(const std::string& s);
  Segment image(std::span<const int> codes);  // <boi> codes <eoi>; returns the codes' positions
  PromptBuilder& action(std::span<const ActionBin> bins);
  std::vector<int>& tokens() { return tokens_; }

 private:
  const Vocabulary& vocab_;
  const BpeTokenizer& text_;
  std::vector<int> tokens_;
};

std::string format_pose(const PosePrompt& p, PromptTemplate t);

// The paper's "Action Format" paragraph, shared by both roles' full templates.
extern const char* const kActionFormatText;

// The official action prompt (the planner's action_prompt dispatches here).
Prompt official_action_prompt(const Vocabulary& vocab, const BpeTokenizer& text, const PromptInputs& in);

// The world-model role: task text, the next action, start pose, Start, Goal, Current; ends with
// the end-of-turn separator. The target that follows is <boi> N codes <eoi>.
Prompt visualization_prompt(const Vocabulary& vocab, const BpeTokenizer& text, PromptTemplate t, const PromptInputs& in,
                            std::span<const ActionBin> action);

}  // namespace uniwm::worldmodel
