#include "planner/evaluation.h"

#include <algorithm>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "planner/episode_map.h"
#include "planner/eval_report.h"
#include "planner/imagination_eval.h"
#include "planner/local_components.h"
#include "planner/orderings.h"
#include "planner/progress_line.h"
#include "planner/sim_views.h"
#include "worldmodel/error.h"
#include "worldmodel/transformer.h"

namespace uniwm::planner {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace worldmodel;

namespace {

std::vector<dataset::Episode> eval_episodes(const std::string& dir, const EvalConfig& c) {
  auto eps = dataset::load_episodes(dir);
  const auto generator = generator_of(dir);
  std::vector<dataset::Episode> out;
  if (c.task_steps < 0) throw UsageError("eval: --task-steps must be 0 (whole trajectories) or positive");
  for (auto& e : eps) {
    if (generator && dataset::in_test_split(e.trajectory, c.test_fraction, c.split_seed) == c.training_split) continue;
    // Benchmark v2: every trajectory gives consecutive tasks of the dataset's task length (or --task-steps).
    if (generator && generator->benchmark == 2) {
      std::vector<dataset::Episode> one;
      one.push_back(std::move(e));
      for (auto& t : episodes_as_tasks(dir, std::move(one), c.task_steps)) out.push_back(std::move(t));
      continue;
    }
    if (c.task_steps > 0 && e.steps() > c.task_steps) {
      e.actions.resize(static_cast<std::size_t>(c.task_steps));
      e.poses.resize(static_cast<std::size_t>(c.task_steps) + 1);
      e.frames.resize(static_cast<std::size_t>(c.task_steps) + 1);
    }
    out.push_back(std::move(e));
  }
  if (static_cast<int>(out.size()) > c.max_episodes) out.resize(c.max_episodes);
  if (out.empty()) throw Error(dir + ": no usable trajectory to evaluate");
  return out;
}

// The first `n` episodes of a variant on a generated dataset, each over its world's map with
// its seen and imagined views below: maps/<dataset>_<variant>_<trajectory>_f<first frame>.png.
void write_episode_maps(const fs::path& dir, const sim::GenerateConfig& g, const std::vector<EpisodeRecord>& records,
                        const std::string& dataset, const std::string& variant, int n, const ImageTokenizer& images) {
  if (n <= 0) return;
  fs::create_directories(dir);
  const std::string safe = file_safe(variant);
  for (int i = 0; i < std::min<int>(n, static_cast<int>(records.size())); ++i) {
    const auto& r = records[static_cast<std::size_t>(i)];
    const sim::World world = sim::world_for(g, trajectory_index(r.trajectory));
    const fs::path png = dir / (dataset + "_" + safe + "_" + r.trajectory + "_f" + std::to_string(r.first_frame) + ".png");
    if (!cv::imwrite(png.string(), draw_episode_sheet(world, g.render, r, images))) throw Error(png.string() + ": cannot write");
  }
}

struct Dataset {
  std::string name;
  std::vector<dataset::Episode> episodes;
  std::optional<sim::GenerateConfig> generator;
};

// The components a variant runs on: the remote ones for the main model when given, else
// in-process ones (the pair's two backbones behind one).
class VariantComponents {
 public:
  VariantComponents(const Variant& v, const EvalModels& models, const EvalComponents& remote)
      : local_(*v.bundle), store_(v.config.memory_config) {
    const bool is_main = v.bundle == &models.main;
    if (v.world) {
      world_.emplace(*v.world);
      pair_.emplace(local_, *world_);
    }
    backbone_ = pair_ ? static_cast<Backbone*>(&*pair_) : is_main && remote.backbone ? remote.backbone : &local_;
    memory_ = is_main && remote.memory ? remote.memory : &store_;
    hooks_ = is_main ? remote.hooks : EpisodeHooks{};
  }
  Backbone& backbone() { return *backbone_; }
  MemoryStore& memory() { return *memory_; }
  const EpisodeHooks& hooks() const { return hooks_; }

 private:
  LocalBackbone local_;
  LocalMemoryStore store_;
  std::optional<LocalBackbone> world_;
  std::optional<PairBackbone> pair_;
  Backbone* backbone_ = nullptr;
  MemoryStore* memory_ = nullptr;
  EpisodeHooks hooks_;
};

json settings_of(const EvalConfig& c, const EvalModels& m) {
  return {{"model", c.model},
          {"baseline", c.baseline},
          {"predict_both", c.predict_both},
          {"data", c.data},
          {"max_steps", c.max_steps},
          {"task_steps", c.task_steps},
          {"max_episodes", c.max_episodes},
          {"test_fraction", c.test_fraction},
          {"split_seed", c.split_seed},
          {"training_split", c.training_split},
          {"stop_threshold", m.main.decoding.stop_threshold},
          {"bin_choice", worldmodel::to_string(m.main.decoding.bins)},
          {"image_code_choice", worldmodel::to_string(m.main.image_decoding.value_or(m.main.decoding).codes)},
          {"sampling",
           {{"temperature", m.main.decoding.sampling.temperature},
            {"top_k", m.main.decoding.sampling.top_k},
            {"top_p", m.main.decoding.sampling.top_p},
            {"seed", m.main.decoding.sampling.seed}}},
          {"image_sampling", m.main.image_decoding ? json{{"temperature", m.main.image_decoding->sampling.temperature},
                                                          {"top_k", m.main.image_decoding->sampling.top_k},
                                                          {"top_p", m.main.image_decoding->sampling.top_p}}
                                                   : json("as the actions")},
          {"memory", m.main.memory.to_json()}};
}

}  // namespace

json evaluate(const EvalConfig& c, const EvalComponents& remote) {
  // Every input is checked before the long work.
  const EvalModels models = EvalModels::load(c);
  return evaluate(c, models, remote);
}

json evaluate(const EvalConfig& c, const EvalModels& models, const EvalComponents& remote) {
  set_num_threads(c.threads);
  const std::vector<Variant> variants = build_variants(c, models);
  std::vector<Dataset> datasets;
  for (const auto& d : c.data) {
    const std::string name = fs::path(d).filename().string();
    // Rows and paired orderings are keyed by the folder's name: two of one name would merge.
    for (const Dataset& seen : datasets)
      if (seen.name == name) throw UsageError("eval: two --data folders are named '" + name + "' (" + d + "): each dataset's name must be unique");
    datasets.push_back({name, eval_episodes(d, c), generator_of(d)});
  }
  fs::create_directories(c.out);
  std::ofstream trajectories(fs::path(c.out) / "trajectories.jsonl");
  json metrics = json::object();
  std::map<std::string, std::vector<EpisodeRecord>> by_variant;  // over every dataset, for the pooled intervals
  ProgressLine progress;
  for (const Dataset& d : datasets) {
    // Frames are encoded once per model, not once per variant.
    std::map<const ModelBundle*, CodeCache> caches;
    auto tokenizer_of = [&](const ModelBundle& b) -> const ImageTokenizer& {
      return (&b == &models.main && remote.tokenizer) ? *remote.tokenizer : *b.images;
    };
    auto cache_for = [&](const ModelBundle& b) -> CodeCache& { return caches.try_emplace(&b, tokenizer_of(b)).first->second; };
    for (const Variant& v : variants) {
      if (v.closed_loop && !d.generator) continue;
      VariantComponents parts(v, models, remote);
      std::vector<EpisodeRecord> records;
      for (const dataset::Episode& e : d.episodes) {
        const EpisodeTask task{d.name, e, d.generator ? &*d.generator : nullptr};
        records.push_back(run_episode(v, task, parts.backbone(), parts.memory(), cache_for(*v.bundle), tokenizer_of(*v.bundle), parts.hooks()));
        trajectories << records.back().to_json().dump() << "\n";
        progress.update(d.name + " " + v.name + ": " + std::to_string(records.size()) + "/" + std::to_string(d.episodes.size()) + " episodes",
                        static_cast<long long>(records.size()), static_cast<long long>(d.episodes.size()));
      }
      metrics[d.name][v.name] = variant_metrics(records, v.closed_loop);
      auto& all = by_variant[v.name];
      all.insert(all.end(), records.begin(), records.end());
      plot_overlays(fs::path(c.out) / overlay_file_name(d.name, v.name), records, d.name + " " + v.name);
      if (d.generator)
        write_episode_maps(fs::path(c.out) / "maps", *d.generator, records, d.name, v.name, c.map_episodes, tokenizer_of(*v.bundle));
    }
    if (c.image_episodes > 0) {
      LocalBackbone local(models.main);
      Backbone& backbone = remote.backbone ? *remote.backbone : local;
      metrics[d.name]["imagination"] = imagination(models.main, tokenizer_of(models.main), backbone, cache_for(models.main), d.episodes,
                                                   c.image_episodes, fs::path(c.out) / ("imagination_" + d.name + ".png"));
    }
    progress.finish();
  }
  if (datasets.size() > 1) {
    metrics["pooled"] = pooled_metrics(metrics);
    add_pooled_intervals(metrics["pooled"], by_variant);
  }
  // The paper's claims, each as a paired difference over every task of the split.
  if (json order = orderings(by_variant); !order.empty()) metrics[kOrderingsKey] = order;
  write_report(c.out, metrics, settings_of(c, models), c.image_episodes > 0);
  return metrics;
}

}  // namespace uniwm::planner
