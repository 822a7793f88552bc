#include "planner/action_prompt.h"

namespace uniwm::planner {

using namespace worldmodel;

Prompt action_prompt(const Vocabulary& vocab, const BpeTokenizer& text, PromptTemplate t, const PromptInputs& in) {
  if (t == PromptTemplate::Official) return official_action_prompt(vocab, text, in);
  PromptBuilder b(vocab, text);
  Prompt p;
  b.special(vocab.bos());
  if (is_compact(t)) {
    b.text("act");
    b.image(in.start);
    b.image(in.goal);
    p.current_span = b.image(in.current);
    b.text(format_pose(prompt_pose(in, t), t));
  } else {
    b.text(
        "Task: Action Prediction\nDescription: Based on the current first-person observation, starting point observation "
        "and coordinate, goal point observation, predict the next action to take.\nInputs: Starting Pose: " +
        format_pose(in.start_pose, t) + "\nStart observation: ");
    b.image(in.start);
    b.text(" Goal observation: ");
    b.image(in.goal);
    b.text("\nCurrent observation: ");
    p.current_span = b.image(in.current);
    b.text(std::string("\n") + kActionFormatText +
           " If the agent reaches the goal or believes it has reached, it should predict 'Stop'.\n-Output format: "
        "Move by dx: <dx>, dy: <dy>, dyaw: <dyaw>\nGoal: Predict the next action to approach the goal observation.\n"
        "Predicted Action: ");
  }
  b.special(vocab.end_of_turn());
  p.tokens = std::move(b.tokens());
  return p;
}

}  // namespace uniwm::planner
