#pragma once
// Imagined views for training the planner on what it sees open loop. Open loop, every current
// view after the start is the model's own imagination, never a real frame; a planner trained on
// real frames alone follows an imagined view's artefacts and never sees an imagined goal view
// with Stop as its label (docs/RESULTS.md, session 20: no short task stopped open loop).
// `uniwm imagine` rolls each chosen training task out from its first frame under the recorded
// actions (the SSIM@n rollout of the imagination eval) and stores the view imagined for every
// later frame; `augment.imagined_views` then trains planner samples on them, labelled with the
// recorded moves and Stop.
//
// File: JSON lines. The first line is the header {"uniwm_imagined_views": 1, "model": ...,
// "tokens_per_image": N}; each further line one task: {"dataset", "trajectory", "first_frame",
// "steps", "views"}, views[k] the codes imagined for the task's frame k + 1.
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "dataset/preprocess.h"
#include "planner/interfaces.h"
#include "planner/model_bundle.h"
#include "planner/rollout.h"
#include "planner/training_sequences.h"

namespace uniwm::planner {

// The view the model imagines after `bins` from the prompt inputs' current view (no memory),
// nullopt when its output opened no image.
std::optional<std::vector<int>> imagine_view(const ModelBundle& m, const RolloutContext& ctx, Backbone& backbone,
                                             const worldmodel::PromptInputs& in, std::span<const worldmodel::ActionBin> bins);

class ImaginedViews {
 public:
  // Reads and checks the files (their header, each task's keys, view count and codes); throws
  // naming the file and line at fault.
  static ImaginedViews load(const std::vector<std::string>& files, int tokens_per_image, int codebook_size);
  // The codes imagined for frame `frame` (>= 1) of the task, nullptr when the task or frame is
  // not covered. Throws when the task is covered with another step count (another split).
  const std::vector<int>* view(const dataset::Episode& task, int frame) const;
  bool covers(const dataset::Episode& task) const;
  std::size_t tasks() const { return views_.size(); }

 private:
  std::map<std::string, std::vector<std::vector<int>>> views_;  // task key -> views of frames 1..steps
  std::map<std::string, std::string> origin_;                  // task key -> "file:line"
};

struct ImagineConfig {
  std::string model;
  std::vector<std::string> data;
  double test_fraction = 0.1;
  std::uint64_t split_seed = 0;
  int max_tasks = 500;       // per dataset, a seeded choice among its training tasks
  std::uint64_t seed = 0;
  int threads = 2;
  std::string out;
};

struct ImagineSummary {
  int tasks = 0, views = 0, tasks_without_view = 0;
  double seconds = 0;
};

// Writes config.out (atomically); progress gets (tasks done, tasks chosen).
ImagineSummary imagine_training_views(const ImagineConfig& config, const std::function<void(int, int)>& progress = {});

}  // namespace uniwm::planner
