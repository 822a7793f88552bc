#include "worldmodel/prompt.h"

#include <cmath>
#include <cstdio>

#include "worldmodel/error.h"
#include "worldmodel/official_prompt.h"

namespace uniwm::worldmodel {

PromptTemplate parse_prompt_template(const std::string& name) {
  if (name == "compact") return PromptTemplate::Compact;
  if (name == "paper") return PromptTemplate::Paper;
  if (name == "official") return PromptTemplate::Official;
  if (name == "compact_pose") return PromptTemplate::CompactPose;
  throw Error("unknown prompt template '" + name + "' (compact, compact_pose, paper or official)");
}

bool is_compact(PromptTemplate t) { return t == PromptTemplate::Compact || t == PromptTemplate::CompactPose; }

PosePrompt prompt_pose(const PromptInputs& in, PromptTemplate t) {
  if (t != PromptTemplate::CompactPose) return in.start_pose;
  if (!in.current_pose) throw Error("prompt template compact_pose: the prompt inputs carry no current pose");
  const PosePrompt& s = in.start_pose;
  const PosePrompt& c = *in.current_pose;
  const double dx = c.x - s.x, dy = c.y - s.y;
  // What prints as "-0.00" is shown as 0: at the start, and wherever the start's frame leaves a
  // rounding error, the prompt says "0.00".
  auto shown = [](double v) { return std::abs(v) < 0.005 ? 0.0 : v; };
  return {shown(std::cos(s.yaw) * dx + std::sin(s.yaw) * dy), shown(-std::sin(s.yaw) * dx + std::cos(s.yaw) * dy),
          shown(std::remainder(c.yaw - s.yaw, 2.0 * M_PI))};
}

std::string to_string(PromptTemplate t) {
  switch (t) {
    case PromptTemplate::Compact: return "compact";
    case PromptTemplate::Paper: return "paper";
    case PromptTemplate::Official: return "official";
    case PromptTemplate::CompactPose: return "compact_pose";
  }
  return "?";
}

namespace {

// The official prompts: the images in the order start, goal, current; the memory's span is the
// third image with its markers (memory_bank.py's third <racm3:break> ... <eoss> pair).
Prompt official_prompt(const Vocabulary& vocab, const BpeTokenizer& text, const std::string& prompt, const PromptInputs& in) {
  const auto ids = official::prompt_ids(text, vocab, prompt, {in.start, in.goal, in.current});
  const auto [begin, end] = ids.image_spans.at(2);
  return {ids.ids, Segment{begin, end - begin}};
}

}  // namespace

Prompt official_action_prompt(const Vocabulary& vocab, const BpeTokenizer& text, const PromptInputs& in) {
  return official_prompt(vocab, text,
                         official::action_prompt(official::start_pose_text(in.start_pose.x, in.start_pose.y, in.start_pose.yaw),
                                                 official::ranges_for(in.dataset)),
                         in);
}

PromptBuilder& PromptBuilder::special(int id) {
  vocab_.check(id, "prompt");
  tokens_.push_back(id);
  return *this;
}

PromptBuilder& PromptBuilder::text(const std::string& s) {
  for (int id : text_.encode(s)) tokens_.push_back(vocab_.text_token(id));
  return *this;
}

Segment PromptBuilder::image(std::span<const int> codes) {
  tokens_.push_back(vocab_.begin_image());
  const int begin = static_cast<int>(tokens_.size());
  for (int c : codes) tokens_.push_back(vocab_.image_token(c));
  tokens_.push_back(vocab_.end_image());
  return {begin, static_cast<int>(codes.size())};
}

PromptBuilder& PromptBuilder::action(std::span<const ActionBin> bins) {
  for (const auto& b : bins) tokens_.push_back(vocab_.action_token(b));
  return *this;
}

std::string format_pose(const PosePrompt& p, PromptTemplate t) {
  char buf[128];
  if (t == PromptTemplate::Paper) std::snprintf(buf, sizeof buf, "(%.8f, %.8f, %.8f)", p.x, p.y, p.yaw);
  else std::snprintf(buf, sizeof buf, "%.2f %.2f %.2f", p.x, p.y, p.yaw);
  return buf;
}

const char* const kActionFormatText =
    "Action Format: The action can be the language command 'Stop', indicating the end of the trajectory. "
    "Alternatively, the action can be shifts composed of three components: - dx: displacement along the agent's facing "
    "direction), - dy: displacement perpendicular to the facing direction), - dyaw: change in heading angle (i.e., how "
    "much the agent rotates). All components are discretized into bin tokens: for example, - `dx pos bin 02`: dx = "
    "+0.02 meters, - `dy neg bin 23`: dy = -0.23 meters, - `dyaw pos bin 26`: counterclockwise rotation of +0.26 "
    "radians.";

Prompt visualization_prompt(const Vocabulary& vocab, const BpeTokenizer& text, PromptTemplate t, const PromptInputs& in,
                            std::span<const ActionBin> action) {
  if (t == PromptTemplate::Official)
    return official_prompt(vocab, text,
                           official::viz_prompt(vocab.actions().action_text(action),
                                                official::start_pose_text(in.start_pose.x, in.start_pose.y, in.start_pose.yaw)),
                           in);
  PromptBuilder b(vocab, text);
  Prompt p;
  b.special(vocab.bos());
  if (is_compact(t)) {
    b.text("see").action(action).text(format_pose(prompt_pose(in, t), t));
    b.image(in.start);
    b.image(in.goal);
    p.current_span = b.image(in.current);
  } else {
    b.text(
        "Task: Navigation Single Step Visualization\nDescription: Given the current first-person observation, predict "
        "the next first-person view observation after the agent executes a specified navigation action. To assist your "
        "prediction, you may refer to the start observation and pose (position: x, y and heading: yaw), as well as the "
        "goal and current observation.\nInputs: Next Action: ");
    b.text(vocab.actions().action_text(action).substr(0, 8));  // "Move by "
    for (std::size_t i = 0; i < action.size(); ++i) {
      char v[64];
      std::snprintf(v, sizeof v, "%s%s: %.2f", i ? ", " : "", vocab.actions().config().dims.at(action[i].dim).name.c_str(),
                    vocab.actions().value_of(action[i]));
      b.text(v);
    }
    b.text("\nStarting Pose: " + format_pose(in.start_pose, t) + "\nStart Observation: ");
    b.image(in.start);
    b.text(" Goal Observation: ");
    b.image(in.goal);
    b.text("\nCurrent Observation: ");
    p.current_span = b.image(in.current);
    b.text(std::string("\n") + kActionFormatText +
           "\nSpatial Interpretation: - The magnitude of [dx, dy] reflects how far the agent moves in this step - larger "
           "values indicate greater positional shift, leading to larger visual changes. - dyaw controls the agent's "
           "rotation (change in heading). A positive dyaw indicates a left turn (counter-clockwise), while a negative dyaw "
           "indicates a right turn (clockwise).\nGoal: Predict the most likely next first-person observation, considering "
           "how the movement and rotation implied by `dx`, `dy`, and `dyaw` would affect what the agent sees next.\n"
           "Predicted observation: ");
  }
  b.special(vocab.end_of_turn());
  p.tokens = std::move(b.tokens());
  return p;
}

}  // namespace uniwm::worldmodel
