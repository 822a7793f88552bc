#include "planner/imagined_views.h"

#include <algorithm>
#include <chrono>
#include <fstream>
#include <numeric>
#include <random>

#include <nlohmann/json.hpp>

#include "planner/local_components.h"
#include "planner/trainer.h"
#include "worldmodel/atomic_write.h"
#include "worldmodel/error.h"
#include "worldmodel/transformer.h"

namespace uniwm::planner {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace worldmodel;

namespace {
constexpr int kFormatVersion = 1;

std::string task_key(const std::string& dataset, const std::string& trajectory, int first_frame) {
  return dataset + "/" + trajectory + "@" + std::to_string(first_frame);
}
std::string task_key(const dataset::Episode& e) { return task_key(e.dataset, e.trajectory, e.first_frame); }

std::vector<int> checked_codes(const json& v, int tokens_per_image, int codebook_size, const std::string& where) {
  if (!v.is_array() || static_cast<int>(v.size()) != tokens_per_image)
    throw Error(where + ": a view is not an array of " + std::to_string(tokens_per_image) + " codes");
  std::vector<int> codes;
  for (const auto& c : v) {
    if (!c.is_number_integer() || c.get<int>() < 0 || c.get<int>() >= codebook_size)
      throw Error(where + ": code " + c.dump() + " is not in [0, " + std::to_string(codebook_size) + ")");
    codes.push_back(c.get<int>());
  }
  return codes;
}

// A seeded choice of at most n of each dataset's tasks, in their original order.
std::vector<dataset::Episode> choose_tasks(std::vector<dataset::Episode> tasks, int n, std::uint64_t seed) {
  std::map<std::string, std::vector<std::size_t>> by_dataset;
  for (std::size_t i = 0; i < tasks.size(); ++i) by_dataset[tasks[i].dataset].push_back(i);
  std::vector<std::size_t> keep;
  std::mt19937_64 rng(seed);
  for (auto& [name, idx] : by_dataset) {
    std::shuffle(idx.begin(), idx.end(), rng);
    idx.resize(std::min<std::size_t>(idx.size(), static_cast<std::size_t>(n)));
    keep.insert(keep.end(), idx.begin(), idx.end());
  }
  std::sort(keep.begin(), keep.end());
  std::vector<dataset::Episode> out;
  for (std::size_t i : keep) out.push_back(std::move(tasks[i]));
  return out;
}
}  // namespace

std::optional<std::vector<int>> imagine_view(const ModelBundle& m, const RolloutContext& ctx, Backbone& backbone, const PromptInputs& in,
                                             std::span<const ActionBin> bins) {
  const auto out = backbone.generate(image_prompt(ctx, m.step_strategy, in, bins).tokens, Role::Image,
                                     m.image_decoding.value_or(m.decoding), nullptr);
  return read_view(m.vocab, out, m.images->tokens_per_image());
}

ImaginedViews ImaginedViews::load(const std::vector<std::string>& files, int tokens_per_image, int codebook_size) {
  ImaginedViews v;
  for (const auto& file : files) {
    std::ifstream in(file);
    if (!in) throw Error("imagined views: cannot open '" + file + "'");
    std::string line;
    int number = 0;
    while (std::getline(in, line)) {
      ++number;
      const std::string where = file + ":" + std::to_string(number);
      json j;
      try {
        j = json::parse(line);
      } catch (const json::exception& e) {
        throw Error(where + ": not JSON (" + e.what() + ")");
      }
      if (number == 1) {
        if (!j.is_object() || j.value("uniwm_imagined_views", 0) != kFormatVersion)
          throw Error(where + ": not an imagined-views file (header 'uniwm_imagined_views': 1 missing)");
        if (j.value("tokens_per_image", 0) != tokens_per_image)
          throw Error(where + ": views of " + j.value("tokens_per_image", json(0)).dump() + " codes, the model's tokenizer makes " +
                      std::to_string(tokens_per_image));
        continue;
      }
      try {
        const std::string key = task_key(j.at("dataset").get<std::string>(), j.at("trajectory").get<std::string>(), j.at("first_frame").get<int>());
        const int steps = j.at("steps").get<int>();
        const json& views = j.at("views");
        if (!views.is_array() || static_cast<int>(views.size()) != steps)
          throw Error(where + ": field 'views' must hold 'steps' (" + std::to_string(steps) + ") views");
        if (v.views_.count(key)) throw Error(where + ": task " + key + " is already given at " + v.origin_[key]);
        auto& out = v.views_[key];
        for (const auto& view : views) out.push_back(checked_codes(view, tokens_per_image, codebook_size, where));
        v.origin_[key] = where;
      } catch (const json::exception& e) {
        throw Error(where + ": " + e.what());
      }
    }
    if (number == 0) throw Error("imagined views: '" + file + "' is empty");
  }
  return v;
}

bool ImaginedViews::covers(const dataset::Episode& task) const { return views_.count(task_key(task)) > 0; }

const std::vector<int>* ImaginedViews::view(const dataset::Episode& task, int frame) const {
  const auto it = views_.find(task_key(task));
  if (it == views_.end() || frame < 1) return nullptr;
  if (static_cast<int>(it->second.size()) != task.steps())
    throw Error(origin_.at(it->first) + ": task " + it->first + " has " + std::to_string(it->second.size()) + " imagined views, the data " +
                std::to_string(task.steps()) + " steps (made for other data or another split)");
  return frame <= task.steps() ? &it->second[static_cast<std::size_t>(frame - 1)] : nullptr;
}

ImagineSummary imagine_training_views(const ImagineConfig& c, const std::function<void(int, int)>& progress) {
  if (c.out.empty()) throw UsageError("imagine: --out is required");
  if (c.max_tasks < 1) throw UsageError("imagine: --max-tasks must be at least 1");
  set_num_threads(c.threads);
  const auto t0 = std::chrono::steady_clock::now();
  const ModelBundle m = ModelBundle::load(c.model);
  const auto tasks = choose_tasks(split_episodes(c.data, c.test_fraction, c.split_seed, false), c.max_tasks, c.seed);
  if (tasks.empty()) throw Error("imagine: no training task in the given data");
  LocalBackbone backbone(m);
  CodeCache codes(*m.images);
  const RolloutContext ctx{m.vocab, m.text, m.prompt_template, m.images.get(), m.world_anchor};
  // The official template re-reads the start, the goal and each view fed back (as the
  // imagination eval and the rollout do).
  auto reread = [&](std::vector<int> view, int times) { return reread_view(ctx, std::move(view), times); };
  ImagineSummary s;
  std::vector<json> lines;
  for (std::size_t i = 0; i < tasks.size(); ++i) {
    const dataset::Episode& e = tasks[i];
    backbone.use_prefix_handle(i + 1);  // a task's prompts share their instruction, start and goal
    PromptInputs in = prompt_inputs(codes, e, 0, e.steps(), 0);
    const std::vector<int> start = reread(codes.codes(e.frames.front()), 1), goal = reread(codes.codes(e.frames.back()), 1);
    std::vector<int> current = start;
    in.start = start;
    in.goal = goal;
    json views = json::array();
    for (int t = 0; t < e.steps(); ++t) {
      const auto bins = m.vocab.actions().encode(std::vector<double>(e.actions[t].data(), e.actions[t].data() + 3));
      in.current = current;
      in.current_pose = PosePrompt{e.poses[t].x, e.poses[t].y, e.poses[t].yaw};  // after the recorded actions so far
      const auto view = imagine_view(m, ctx, backbone, in, bins);
      if (!view) break;
      views.push_back(*view);
      current = reread(*view, 2);
    }
    backbone.release_prefix_handle(i + 1);
    if (static_cast<int>(views.size()) == e.steps()) {
      lines.push_back({{"dataset", e.dataset}, {"trajectory", e.trajectory}, {"first_frame", e.first_frame}, {"steps", e.steps()}, {"views", views}});
      ++s.tasks;
      s.views += e.steps();
    } else {
      ++s.tasks_without_view;
    }
    if (progress) progress(static_cast<int>(i) + 1, static_cast<int>(tasks.size()));
  }
  write_file_atomically(c.out, [&](std::ostream& os) {
    os << json{{"uniwm_imagined_views", kFormatVersion}, {"model", c.model}, {"tokens_per_image", m.images->tokens_per_image()}}.dump() << "\n";
    for (const auto& l : lines) os << l.dump() << "\n";
  });
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return s;
}

}  // namespace uniwm::planner
