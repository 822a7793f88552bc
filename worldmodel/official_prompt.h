#pragma once
// The official UniWM code's conventions (F1y1113/UniWM: scripts/prompt_builder.py,
// scripts/action_utils.py, cfg/interleaved.yaml), reproduced byte for byte so that a model
// fine-tuned by that code sees here exactly the text it was trained on: the two prompt texts,
// the start-pose line, the action text with its bin tokens, and the 1554 bin tokens added to
// the tokenizer (in that order, so they get ids 65536.. of Anole's vocabulary).
#include <array>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "worldmodel/bpe_tokenizer.h"
#include "worldmodel/chameleon_vocabulary_map.h"
#include "worldmodel/vocabulary.h"

namespace uniwm::worldmodel::official {

struct Range {
  double lo = 0, hi = 0;
};
struct ActionRanges {
  Range dxy, dyaw;
};

// DATASET_RANGES of action_utils.py by dataset name (tartan_drive, recon, scand, sacson,
// stanford); DEFAULT_RANGES for any other.
ActionRanges ranges_for(const std::string& dataset);

// "Starting Point Coordinate: x=%.3f, y=%.3f, yaw=%.3f\n".
std::string start_pose_text(double x, double y, double yaw);
// build_action_prompt and build_viz_prompt; each "<image>" is a placeholder for an image.
std::string action_prompt(const std::string& start_pose, const ActionRanges& ranges);
std::string viz_prompt(const std::string& decoded_action, const std::string& start_pose);

// action_to_text: "Move by dx: <dx_pos_bin_25>, dy: <dy_neg_bin_03>, dyaw: <dyaw_pos_bin_40>"
// (bin width 0.01, floor of |value| / width, sign from value >= 0).
std::string action_text(double dx, double dy, double dyaw);
inline constexpr const char* kStopText = "Stop";
// The action substep generates free text until <reserved08706> or </s> (train.py's stopping
// criteria), at most this many tokens (its max_new_tokens is the longest target + 100; an
// action text is about 20).
inline constexpr int kActionMaxNewTokens = 128;
// The visualisation substep may write this many tokens beside its image (max_new_tokens is
// image_token_num + 20), sampled at temperature 0.7, top-p 0.9; a <boi> must come among the
// first 19 of them, or there is no image (the official code logs GENERATION_FAILED and ends
// the trajectory).
inline constexpr int kViewExtraTokens = 20;
// extract_bin_values for dx, dy and dyaw of an action text (a missing dimension is 0);
// nullopt for "Stop".
std::optional<std::array<double, 3>> parse_action_text(const std::string& text);

// The bin tokens in the order the official train.py adds them: dx pos 00-246, dx neg 00-246,
// dy pos, dy neg, dyaw pos 00-282, dyaw neg 00-282 (1554).
std::vector<std::string> bin_tokens();

// navigation.py's frames: Image.open(p).convert("RGB").resize((256, 256)), i.e. Pillow's
// default BICUBIC to 256 x 256, before the image processor (at 448 px in UniWM) sees them.
inline constexpr int kFrameSize = 256;
inline constexpr int kImageSize = 448;  // 28 x 28 = 784 codes per view
cv::Mat frame(const cv::Mat& image);

// A prompt as HF's ChameleonProcessor builds it: <s>, then the text with each "<image>"
// replaced by <racm3:break>, the image's codes as vocabulary ids and <eoss>, then the
// separator <reserved08706> (the processor's sep for chat mode).
struct PromptIds {
  std::vector<int> ids;
  std::vector<std::pair<int, int>> image_spans;  // [begin, end) of each image with its markers
};
PromptIds prompt_ids(const BpeTokenizer& text, const ChameleonVocabularyMap& vocab, const std::string& prompt,
                     const std::vector<std::span<const int>>& images);
// The same with a UniWM vocabulary of an Anole folder (Vocabulary::anole).
PromptIds prompt_ids(const BpeTokenizer& text, const Vocabulary& vocab, const std::string& prompt,
                     const std::vector<std::span<const int>>& images);

}  // namespace uniwm::worldmodel::official
