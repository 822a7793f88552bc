#pragma once
// Token sequences of the two roles, in the paper's input order. Each image is wrapped in
// begin-/end-of-image tokens; the codes of the current observation (the third image) form the
// span whose K/V the intra-step memory stores. Two templates: a compact one for models trained
// from scratch, and the paper's full instruction text for an Anole-compatible model.
#include <span>
#include <string>
#include <vector>

#include "worldmodel/bpe_tokenizer.h"
#include "worldmodel/vocabulary.h"

namespace uniwm::worldmodel {

enum class PromptTemplate { Compact, Paper };
PromptTemplate parse_prompt_template(const std::string& name);

struct PosePrompt {
  double x = 0, y = 0, yaw = 0;
};

// What both roles see: the three observations as image codes (0..K-1) and the start pose.
struct PromptInputs {
  std::span<const int> start, goal, current;
  PosePrompt start_pose;
};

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

// The world-model role: task text, the next action, start pose, Start, Goal, Current; ends with
// the end-of-turn separator. The target that follows is <boi> N codes <eoi>.
Prompt visualization_prompt(const Vocabulary& vocab, const BpeTokenizer& text, PromptTemplate t, const PromptInputs& in,
                            std::span<const ActionBin> action);

}  // namespace uniwm::worldmodel
