#include "worldmodel/official_prompt.h"

#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <regex>

#include "worldmodel/chameleon_image_processor.h"
#include "worldmodel/error.h"
#include "worldmodel/pillow_resample.h"

namespace uniwm::worldmodel::official {

namespace {

constexpr double kBinWidth = 0.01;
// cfg/interleaved.yaml's action_token_generation.
constexpr double kMaxDxy = 2.46, kMaxDyaw = 2.82;

// The action definitions both prompts share.
constexpr const char* kActionDefinitions =
    "The action can be the language command 'Stop', indicating the end of the trajectory. Alternatively, the action can be shifts "
    "composed of three components:\n"
    "- dx: displacement along the agent's facing direction),\n"
    "- dy: displacement perpendicular to the facing direction),\n"
    "- dyaw: change in heading angle (i.e., how much the agent rotates).\n"
    "All components are discretized into bin tokens: for example,\n"
    "- `dx pos bin 02`: dx = +0.02 meters,\n"
    "- `dy neg bin 23`: dy = -0.23 meters,\n"
    "- `dyaw pos bin 26`: counterclockwise rotation of +0.26 radians.\n";

constexpr const char* kObservations =
    "- Start Observation: <image> \n"
    "- Goal Observation: <image> \n"
    "- Current Observation: <image> \n";

std::string fixed2(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.2f", v);
  return buf;
}

std::string bin_token(const char* prefix, bool positive, int index) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "<%s_%s_bin_%02d>", prefix, positive ? "pos" : "neg", index);
  return buf;
}

std::string to_bin_token(double value, const char* prefix) {
  return bin_token(prefix, value >= 0, static_cast<int>(std::floor(std::fabs(value) / kBinWidth)));
}

// Python's round(x, 4) on a double: to the nearest multiple of 1e-4, ties to even as
// repr-correct rounding gives (the values here are integers times 0.01, never ties).
double round4(double v) { return std::nearbyint(v * 1e4) / 1e4; }

void add_bins(std::vector<std::string>& out, const char* prefix, double lo, double hi) {
  if (hi >= 0)
    for (int i = 0; i <= static_cast<int>(std::floor(hi / kBinWidth)); ++i) out.push_back(bin_token(prefix, true, i));
  if (lo < 0)
    for (int i = 0; i <= static_cast<int>(std::floor(std::fabs(lo) / kBinWidth)); ++i) out.push_back(bin_token(prefix, false, i));
}

}  // namespace

ActionRanges ranges_for(const std::string& dataset) {
  static const std::map<std::string, ActionRanges> kRanges = {
      {"tartan_drive", {{-2.05, 2.05}, {-0.17, 0.17}}}, {"recon", {{-2.46, 2.46}, {-1.87, 1.87}}},
      {"scand", {{-0.7879, 0.8518}, {-0.48, 0.48}}},    {"sacson", {{-1.35, 1.35}, {-2.82, 2.82}}},
      {"stanford", {{-0.18, 0.18}, {-0.63, 0.63}}}};
  auto it = kRanges.find(dataset);
  return it != kRanges.end() ? it->second : ActionRanges{{-0.18, 0.18}, {-0.4, 0.4}};
}

std::string start_pose_text(double x, double y, double yaw) {
  char buf[160];
  std::snprintf(buf, sizeof buf, "Starting Point Coordinate: x=%.3f, y=%.3f, yaw=%.3f\n", x, y, yaw);
  return buf;
}

std::string action_prompt(const std::string& start_pose, const ActionRanges& r) {
  return std::string("Task: Navigation Action Prediction\n") +
         "Based on the current first-person observation, starting point observation and coordinate, goal point observation, "
         "predict the next action to take. The definition of actions is as follows.\n"
         "Action Definitions: \n" +
         kActionDefinitions +
         "If the agent reaches the goal or believes it has reached, it should predict 'Stop'.\n"
         "Action Format: \n"
         "-Range of dx, dy: [" + fixed2(r.dxy.lo) + ", " + fixed2(r.dxy.hi) + "], -Range of dyaw: [" + fixed2(r.dyaw.lo) + ", " +
         fixed2(r.dyaw.hi) + "]. -Output format: Move by dx: <dx>, dy: <dy>, dyaw: <dyaw>\n"
         "Inputs:\n" +
         kObservations + start_pose + " \n" +
         "Goal: \n"
         "Predict the next action to approach the goal observation";
}

std::string viz_prompt(const std::string& decoded_action, const std::string& start_pose) {
  return std::string("Task: Navigation Single Step Visualization\n") +
         "Description: Given the current first-person observation, predict the next first-person view observation after the "
         "agent executes a specified navigation action.\n To assist your prediction, you may refer to the start observation and "
         "pose (position: x, y and heading: yaw), as well as the goal and current observation.\n"
         "Inputs:\n"
         "Next Action: " + decoded_action + ".\n" + start_pose + " \n" + kObservations +
         "Action Format:\n" + kActionDefinitions +
         "Spatial Interpretation:\n"
         "- The magnitude of [dx, dy] reflects how far the agent moves in this step \xE2\x80\x94 larger values indicate greater "
         "positional shift, leading to larger visual changes \n"
         "- dyaw controls the agent's rotation (change in heading). A positive dyaw indicates a left turn (counter-clockwise), "
         "while a negative dyaw indicates a right turn (clockwise). \n"
         "Goal: \n"
         "Predict the most likely next first-person observation, considering how the movement and rotation implied by `dx`, `dy`, "
         "and `dyaw` would affect what the agent sees next.";
}

std::string action_text(double dx, double dy, double dyaw) {
  return "Move by dx: " + to_bin_token(dx, "dx") + ", dy: " + to_bin_token(dy, "dy") + ", dyaw: " + to_bin_token(dyaw, "dyaw");
}

std::optional<std::array<double, 3>> parse_action_text(const std::string& text) {
  if (text == kStopText) return std::nullopt;
  std::array<double, 3> out{};
  const char* prefixes[3] = {"dx", "dy", "dyaw"};
  for (int d = 0; d < 3; ++d) {
    std::smatch m;
    const std::regex pos(std::string("<") + prefixes[d] + "_pos_bin_(\\d+)>"), neg(std::string("<") + prefixes[d] + "_neg_bin_(\\d+)>");
    if (std::regex_search(text, m, pos)) out[d] = round4(std::stoi(m[1]) * kBinWidth);
    else if (std::regex_search(text, m, neg)) out[d] = round4(-std::stoi(m[1]) * kBinWidth);
  }
  return out;
}

namespace {

struct PromptMarkers {
  int bos, begin_image, end_image;
  std::function<int(int)> image_id;
};

PromptIds build_prompt_ids(const BpeTokenizer& text, const PromptMarkers& m, const std::string& prompt,
                           const std::vector<std::span<const int>>& images) {
  const std::string placeholder = ChameleonVocabularyMap::kImagePlaceholder;
  PromptIds out;
  out.ids.push_back(m.bos);
  std::size_t at = 0, image = 0;
  while (true) {
    const std::size_t next = prompt.find(placeholder, at);
    const std::string piece = prompt.substr(at, next == std::string::npos ? std::string::npos : next - at);
    const auto ids = text.encode(next == std::string::npos ? piece + ChameleonVocabularyMap::kEndOfTurn : piece);
    out.ids.insert(out.ids.end(), ids.begin(), ids.end());
    if (next == std::string::npos) break;
    if (image >= images.size())
      throw Error("official prompt: it has more <image> placeholders than the " + std::to_string(images.size()) + " images given");
    const int begin = static_cast<int>(out.ids.size());
    out.ids.push_back(m.begin_image);
    for (int code : images[image]) out.ids.push_back(m.image_id(code));
    out.ids.push_back(m.end_image);
    out.image_spans.emplace_back(begin, static_cast<int>(out.ids.size()));
    ++image;
    at = next + placeholder.size();
  }
  if (image != images.size())
    throw Error("official prompt: " + std::to_string(images.size()) + " images given for " + std::to_string(image) + " <image> placeholders");
  return out;
}

}  // namespace

PromptIds prompt_ids(const BpeTokenizer& text, const ChameleonVocabularyMap& vocab, const std::string& prompt,
                     const std::vector<std::span<const int>>& images) {
  return build_prompt_ids(text,
                          {vocab.id_of(ChameleonVocabularyMap::kBos), vocab.id_of(ChameleonVocabularyMap::kBeginImage),
                           vocab.id_of(ChameleonVocabularyMap::kEndImage), [&](int code) { return vocab.image_id(code); }},
                          prompt, images);
}

PromptIds prompt_ids(const BpeTokenizer& text, const Vocabulary& vocab, const std::string& prompt,
                     const std::vector<std::span<const int>>& images) {
  return build_prompt_ids(text, {vocab.bos(), vocab.begin_image(), vocab.end_image(), [&](int code) { return vocab.image_token(code); }},
                          prompt, images);
}

cv::Mat frame(const cv::Mat& image) {
  return pillow_resize(to_bgr_like_hf(image, "official frame"), kFrameSize, kFrameSize, PillowFilter::Bicubic);
}

std::vector<std::string> bin_tokens() {
  std::vector<std::string> out;
  add_bins(out, "dx", -kMaxDxy, kMaxDxy);
  add_bins(out, "dy", -kMaxDxy, kMaxDxy);
  add_bins(out, "dyaw", -kMaxDyaw, kMaxDyaw);
  return out;
}

}  // namespace uniwm::worldmodel::official
