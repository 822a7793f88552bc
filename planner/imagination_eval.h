#pragma once
// Imagination quality for `uniwm eval`: one-step and @5 open-loop SSIM/PSNR of imagined views
// under the recorded actions, with the tokenizer's own reconstruction as the upper bound, and a
// picture strip (real, one-step, open loop).
#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "planner/interfaces.h"
#include "planner/model_bundle.h"
#include "planner/training_sequences.h"

namespace uniwm::planner {

nlohmann::json imagination(const ModelBundle& m, const worldmodel::ImageTokenizer& images, Backbone& backbone, CodeCache& codes,
                           const std::vector<dataset::Episode>& eps, int max_episodes, const std::filesystem::path& strip_png);

}  // namespace uniwm::planner
