#include "planner/evaluation.h"

#include <chrono>
#include <map>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "planner/local_components.h"
#include "planner/metrics.h"
#include "planner/sim_views.h"
#include "planner/training_sequences.h"
#include "sim/generator.h"
#include "worldmodel/atomic_write.h"
#include "worldmodel/json_file.h"
#include "worldmodel/error.h"
#include "worldmodel/transformer.h"

namespace uniwm::planner {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace worldmodel;

namespace {

struct Variant {
  std::string name;
  const ModelBundle* bundle;
  RolloutConfig config;
  bool closed_loop = false;  // execute in the simulator (generated datasets only)
  const ModelBundle* world = nullptr;  // the separate pair: imagined views from this model
};

// The pair must read and write the same tokens: the same vocabulary layout, text tokenizer,
// prompt template and image codebook.
void check_pair(const ModelBundle& planner, const ModelBundle& world, const std::string& planner_dir, const std::string& world_dir) {
  const std::string both = planner_dir + " and " + world_dir;
  if (planner.vocab.size() != world.vocab.size())
    throw Error("separate pair: " + both + " have vocabularies of " + std::to_string(planner.vocab.size()) + " and " +
                std::to_string(world.vocab.size()) + " ids");
  if (planner.prompt_template != world.prompt_template) throw Error("separate pair: " + both + " use different prompt templates");
  if (planner.images->tokens_per_image() != world.images->tokens_per_image() ||
      planner.images->codebook().rows() != world.images->codebook().rows() ||
      planner.images->codebook().cols() != world.images->codebook().cols() ||
      planner.images->codebook() != world.images->codebook())
    throw Error("separate pair: " + both + " have different image tokenizers (train both with the same 'image_tokenizer')");
  const std::string probe = "act see Stop " + format_pose({1.25, -3.5, 0.75}, planner.prompt_template);
  if (planner.text.encode(probe) != world.text.encode(probe))
    throw Error("separate pair: " + both + " have different text tokenizers (train both on the same data)");
}

std::vector<dataset::Episode> eval_episodes(const std::string& dir, const EvalConfig& c) {
  auto eps = dataset::load_episodes(dir);
  const bool generated = fs::exists(fs::path(dir) / "dataset.json");
  std::vector<dataset::Episode> out;
  if (c.task_steps < 0) throw UsageError("eval: --task-steps must be 0 (whole trajectories) or positive");
  for (auto& e : eps) {
    if (generated && dataset::in_test_split(e.trajectory, c.test_fraction, c.split_seed) == c.training_split) continue;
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

json pose_list(const std::vector<dataset::Pose2>& poses, double scale) {
  json a = json::array();
  for (const auto& p : poses) a.push_back({p.x * scale, p.y * scale, p.yaw});
  return a;
}

void plot_overlays(const fs::path& path, const std::vector<std::vector<dataset::Pose2>>& gt,
                   const std::vector<std::vector<dataset::Pose2>>& pred, const std::string& title) {
  const int cell = 220, cols = 3;
  const int n = std::min<int>(static_cast<int>(gt.size()), 6);
  if (n == 0) return;
  const int rows = (n + cols - 1) / cols;
  cv::Mat img(rows * cell + 24, cols * cell, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(img, title + "  (green: ground truth, red: predicted)", {6, 17}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
  for (int i = 0; i < n; ++i) {
    double minx = 1e9, maxx = -1e9, miny = 1e9, maxy = -1e9;
    for (const auto* v : {&gt[i], &pred[i]})
      for (const auto& p : *v) minx = std::min(minx, p.x), maxx = std::max(maxx, p.x), miny = std::min(miny, p.y), maxy = std::max(maxy, p.y);
    const double span = std::max({maxx - minx, maxy - miny, 1e-6});
    const int ox = (i % cols) * cell, oy = 24 + (i / cols) * cell;
    auto px = [&](const dataset::Pose2& p) {
      return cv::Point(ox + 15 + static_cast<int>((p.x - minx) / span * (cell - 30)),
                       oy + cell - 15 - static_cast<int>((p.y - miny) / span * (cell - 30)));
    };
    for (const auto& [v, col] : {std::pair{&gt[i], cv::Scalar(40, 160, 40)}, std::pair{&pred[i], cv::Scalar(40, 40, 210)}}) {
      for (std::size_t k = 0; k + 1 < v->size(); ++k) cv::line(img, px((*v)[k]), px((*v)[k + 1]), col, 2, cv::LINE_AA);
      for (const auto& p : *v) cv::circle(img, px(p), 3, col, -1, cv::LINE_AA);
    }
    cv::rectangle(img, {ox + 2, oy + 2}, {ox + cell - 2, oy + cell - 2}, {200, 200, 200});
  }
  cv::imwrite(path.string(), img);
}

// One-step and @5 imagination under ground-truth actions, and the tokenizer's upper bound.
json imagination(const ModelBundle& m, const ImageTokenizer& images, Backbone& backbone, CodeCache& codes, const std::vector<dataset::Episode>& eps,
                 int max_episodes, const fs::path& strip_png) {
  std::vector<cv::Mat> strip_real, strip_one, strip_open;
  double s1 = 0, p1 = 0, s5 = 0, p5 = 0, st = 0, pt = 0;
  int n1 = 0, n5 = 0;
  for (int e = 0; e < std::min<int>(max_episodes, static_cast<int>(eps.size())); ++e) {
    const auto& ep = eps[e];
    std::vector<int> current = codes.codes(ep.frames[0]);
    for (int t = 0; t < ep.steps() && t < 5; ++t) {
      PromptInputs pin = prompt_inputs(codes, ep, 0, ep.steps(), t);
      const std::vector<int> gt_current = codes.codes(ep.frames[t]);
      const auto bins = m.vocab.actions().encode(std::vector<double>(ep.actions[t].data(), ep.actions[t].data() + 3));
      auto imagine = [&](std::span<const int> cur) {
        pin.current = cur;
        const RolloutContext ctx{m.vocab, m.text, m.prompt_template};
        const auto img = backbone.generate(image_prompt(ctx, m.step_strategy, pin, bins), Role::Image, SamplingParams{}, nullptr);
        std::vector<int> out;
        for (std::size_t k = 1; k + 1 < img.size(); ++k) out.push_back(m.vocab.image_code(img[k]));
        return out;
      };
      const cv::Mat truth = images.preprocess(read_image(ep.frames[t + 1]));
      const cv::Mat one = images.decode(imagine(gt_current));
      s1 += ssim(one, truth);
      p1 += std::min(psnr(one, truth), 100.0);
      const cv::Mat rec = images.decode(codes.codes(ep.frames[t + 1]));
      st += ssim(rec, truth);
      pt += std::min(psnr(rec, truth), 100.0);
      ++n1;
      current = imagine(current);  // open loop: feed back the imagination
      if (e == 0) {
        strip_real.push_back(truth);
        strip_one.push_back(one);
        strip_open.push_back(images.decode(current));
      }
      if (t == 4) {
        const cv::Mat five = images.decode(current);
        s5 += ssim(five, truth);
        p5 += std::min(psnr(five, truth), 100.0);
        ++n5;
      }
    }
  }
  if (!strip_real.empty()) {
    // Rows: real next frames, one-step imagination, open-loop imagination.
    cv::Mat a, b, d, sheet;
    cv::hconcat(strip_real, a);
    cv::hconcat(strip_one, b);
    cv::hconcat(strip_open, d);
    cv::vconcat(std::vector<cv::Mat>{a, b, d}, sheet);
    cv::resize(sheet, sheet, {}, 2.0, 2.0, cv::INTER_NEAREST);
    cv::imwrite(strip_png.string(), sheet);
  }
  json j = {{"frames", n1}, {"ssim_1", n1 ? s1 / n1 : 0}, {"psnr_1", n1 ? p1 / n1 : 0},
            {"tokenizer_ssim", n1 ? st / n1 : 0}, {"tokenizer_psnr", n1 ? pt / n1 : 0}, {"episodes_at_5", n5}};
  if (n5) j["ssim_5"] = s5 / n5, j["psnr_5"] = p5 / n5;
  return j;
}

}  // namespace

std::uint64_t episode_id(const std::string& dataset, const std::string& trajectory, const std::string& variant) {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a: stable across runs and machines
  for (char ch : dataset + "\n" + trajectory + "\n" + variant) h = (h ^ static_cast<unsigned char>(ch)) * 1099511628211ull;
  return h;
}

json evaluate(const EvalConfig& c, const EvalComponents& remote) {
  set_num_threads(c.threads);
  // Every input is checked before the long work.
  if (c.memory_modes.empty()) throw UsageError("eval: --memory names no variant (none, intra, intra+cross)");
  ModelBundle main = ModelBundle::load(c.model);
  std::optional<ModelBundle> baseline;
  if (!c.baseline.empty()) baseline.emplace(ModelBundle::load(c.baseline));
  std::optional<ModelBundle> pair_planner, pair_world;
  if (c.pair_planner.empty() != c.pair_world.empty()) throw UsageError("eval: the separate pair needs both a planner and a world model");
  if (!c.pair_planner.empty()) {
    pair_planner.emplace(ModelBundle::load(c.pair_planner));
    pair_world.emplace(ModelBundle::load(c.pair_world));
    check_pair(*pair_planner, *pair_world, c.pair_planner, c.pair_world);
  }
  std::optional<ModelBundle> both;
  if (!c.predict_both.empty()) {
    both.emplace(ModelBundle::load(c.predict_both));
    if (both->step_strategy != StepStrategy::PredictBoth)
      throw UsageError("eval: --predict-both " + c.predict_both + " was trained with step_strategy " + to_string(both->step_strategy) +
                       " (its uniwm.json), not predict_both");
  }
  if (c.stop_threshold && !(*c.stop_threshold > 0.0 && *c.stop_threshold < 1.0))
    throw UsageError("eval: --stop-threshold " + std::to_string(*c.stop_threshold) + " is not inside (0, 1)");
  // Decoding overrides apply to every model that plans (the pair's world model never decides a move).
  for (std::optional<ModelBundle>* b : {&baseline, &pair_planner, &both})
    if (*b) {
      if (c.stop_threshold) (*b)->stop_threshold = *c.stop_threshold;
      if (c.bin_choice) (*b)->bin_choice = *c.bin_choice;
    }
  if (c.stop_threshold) main.stop_threshold = *c.stop_threshold;
  if (c.bin_choice) main.bin_choice = *c.bin_choice;
  struct Dataset {
    std::string name;
    std::vector<dataset::Episode> episodes;
    std::optional<sim::GenerateConfig> generator;
  };
  std::vector<Dataset> datasets;
  for (const auto& d : c.data) datasets.push_back({fs::path(d).filename().string(), eval_episodes(d, c), generator_of(d)});
  std::vector<Variant> variants;
  for (const auto& mode : c.memory_modes) {
    RolloutConfig rc;
    rc.max_steps = c.max_steps;
    rc.memory = parse_memory_mode(mode);
    rc.memory_layers = main.memory.layers;
    rc.current_span_only = main.memory.current_span_only;
    rc.step_strategy = main.step_strategy;
    variants.push_back({"uniwm/" + mode, &main, rc});
  }
  if (c.closed_loop) {
    RolloutConfig rc = variants.back().config;
    variants.push_back({"uniwm/" + memory_mode_name(rc.memory) + "/closed-loop", &main, rc, true});
  }
  if (both) {
    RolloutConfig rc;
    rc.max_steps = c.max_steps;
    rc.memory = parse_memory_mode(c.memory_modes.back());
    rc.memory_layers = both->memory.layers;
    rc.current_span_only = both->memory.current_span_only;
    rc.step_strategy = StepStrategy::PredictBoth;
    const std::string name = "predict-both/" + memory_mode_name(rc.memory);
    variants.push_back({name, &*both, rc});
    if (c.closed_loop) variants.push_back({name + "/closed-loop", &*both, rc, true});
  }
  if (baseline) {
    RolloutConfig rc;
    rc.max_steps = c.max_steps;
    rc.memory = MemoryMode::None;
    rc.imagine = false;
    variants.push_back({"direct-policy", &*baseline, rc});
  }
  if (pair_planner) {
    RolloutConfig rc;
    rc.max_steps = c.max_steps;
    rc.memory = MemoryMode::None;
    variants.push_back({"separate-pair", &*pair_planner, rc, false, &*pair_world});
  }
  fs::create_directories(c.out);
  std::ofstream traj_log(fs::path(c.out) / "trajectories.jsonl");
  json metrics = json::object();
  for (const auto& [name, eps, generator] : datasets) {
    // Frames are encoded once per model, not once per variant.
    std::map<const ModelBundle*, CodeCache> caches;
    auto tokenizer_of = [&](const ModelBundle& b) -> const ImageTokenizer& {
      return (&b == &main && remote.tokenizer) ? *remote.tokenizer : *b.images;
    };
    auto cache_for = [&](const ModelBundle& b) -> CodeCache& { return caches.try_emplace(&b, tokenizer_of(b)).first->second; };
    for (const auto& v : variants) {
      if (v.closed_loop && !generator) continue;
      LocalBackbone local_backbone(*v.bundle->model, v.bundle->vocab, v.bundle->images->tokens_per_image(), v.bundle->stop_threshold, v.bundle->bin_choice);
      LocalMemoryStore local_store(v.bundle->memory);
      const bool is_main = v.bundle == &main;
      std::optional<LocalBackbone> world_backbone;
      std::optional<PairBackbone> pair_backbone;
      if (v.world) {
        world_backbone.emplace(*v.world->model, v.world->vocab, v.world->images->tokens_per_image());
        pair_backbone.emplace(local_backbone, *world_backbone);
      }
      Backbone& backbone = pair_backbone ? *pair_backbone : is_main && remote.backbone ? *remote.backbone : local_backbone;
      MemoryStore& store = is_main && remote.memory ? *remote.memory : local_store;
      CodeCache& codes = cache_for(*v.bundle);
      const RolloutContext ctx{v.bundle->vocab, v.bundle->text, v.bundle->prompt_template};
      double sr = 0, ate_sum = 0, rpe_t = 0, rpe_r = 0, secs = 0, steps = 0, final_dist = 0, collisions = 0, stopped = 0;
      std::vector<std::vector<dataset::Pose2>> gt_all, pred_all;
      for (std::size_t i = 0; i < eps.size(); ++i) {
        const auto& e = eps[i];
        RolloutInputs in;
        in.start = codes.codes(e.frames.front());
        in.goal = codes.codes(e.frames.back());
        in.start_pose = e.poses.front();
        in.episode = episode_id(name, e.trajectory, v.name);
        const double scale = e.step_length;
        std::optional<sim::World> world;
        std::optional<sim::Simulator> simulator;
        int collided = 0;
        if (v.closed_loop) {
          world.emplace(sim::world_for(*generator, trajectory_index(e.trajectory)));
          simulator.emplace(*world, generator->render);
          simulator->reset({e.poses.front().x * scale, e.poses.front().y * scale, e.poses.front().yaw});
          in.execute = [&](const Eigen::Vector3d& a) {
            const auto res = simulator->step({a[0] * scale, a[1] * scale, a[2]});
            collided += res.collided;
            cv::Mat rgb;
            simulator->observe(rgb);
            return tokenizer_of(*v.bundle).encode(rgb);
          };
        }
        const json start_record = {{"dataset", name}, {"trajectory", e.trajectory}, {"variant", v.name}, {"episode", in.episode},
                                   {"start", pose_list({e.poses.front()}, scale)[0]}, {"goal", pose_list({e.poses.back()}, scale)[0]},
                                   {"step_length", scale}};
        if (remote.on_episode_start) remote.on_episode_start(start_record);
        RolloutConfig vc = v.config;
        if (remote.on_step) vc.on_step = [&](int t, const RolloutStep& s) { remote.on_step(in.episode, t, s); };
        RolloutResult r = rollout(ctx, backbone, store, in, vc);
        if (simulator) r.poses.back() = {simulator->pose().x / scale, simulator->pose().y / scale, simulator->pose().yaw};
        collisions += collided;
        auto metres = [&](std::vector<dataset::Pose2> p) {
          for (auto& q : p) q.x *= scale, q.y *= scale;
          return p;
        };
        const auto gt = metres(e.poses), pred = metres(r.poses);
        const bool ok = success(pred.back(), gt.back(), scale);
        const Rpe rp = rpe(pred, gt);
        const double a = ate(pred, gt);
        sr += ok;
        stopped += r.stopped;
        ate_sum += a;
        rpe_t += rp.translation;
        rpe_r += rp.rotation;
        final_dist += std::hypot(pred.back().x - gt.back().x, pred.back().y - gt.back().y);
        double ep_secs = 0;
        json actions = json::array(), per_step = json::array(), imagined = json::array();
        for (const auto& s : r.steps) {
          ep_secs += s.seconds;
          per_step.push_back(s.seconds);
          actions.push_back(s.stop ? json("Stop") : json{s.action[0] * scale, s.action[1] * scale, s.action[2]});
          imagined.push_back(s.imagined);
        }
        secs += ep_secs;
        steps += static_cast<double>(r.steps.size());
        const json record = {{"dataset", name}, {"trajectory", e.trajectory}, {"variant", v.name}, {"episode", in.episode},
                             {"success", ok}, {"ate", a}, {"ground_truth", pose_list(e.poses, scale)},
                             {"predicted", pose_list(r.poses, scale)}, {"actions", actions}, {"imagined", imagined},
                             {"step_seconds", per_step}, {"stopped", r.stopped}};
        traj_log << record.dump() << "\n";
        if (remote.on_episode_end) remote.on_episode_end(record);
        gt_all.push_back(gt);
        pred_all.push_back(pred);
        std::cerr << "\r" << name << " " << v.name << ": " << i + 1 << "/" << eps.size() << " episodes   " << std::flush;
      }
      const double n = static_cast<double>(eps.size());
      metrics[name][v.name] = {{"episodes", eps.size()}, {"sr", sr / n}, {"ate", ate_sum / n}, {"rpe_translation", rpe_t / n},
                               {"rpe_rotation", rpe_r / n}, {"final_distance", final_dist / n}, {"stopped", stopped / n},
                               {"seconds_per_step", steps > 0 ? secs / steps : 0}, {"seconds_per_trajectory", secs / n}};
      if (v.closed_loop) metrics[name][v.name]["collisions_per_episode"] = collisions / n;
      std::string safe = v.name;
      std::replace(safe.begin(), safe.end(), '/', '_');
      std::replace(safe.begin(), safe.end(), '+', '_');
      plot_overlays(fs::path(c.out) / ("trajectories_" + name + "_" + safe + ".png"), gt_all, pred_all, name + " " + v.name);
    }
    if (c.image_episodes > 0) {
      LocalBackbone local_backbone(*main.model, main.vocab, main.images->tokens_per_image(), main.stop_threshold, main.bin_choice);
      Backbone& backbone = remote.backbone ? *remote.backbone : local_backbone;
      CodeCache& codes = cache_for(main);
      metrics[name]["imagination"] = imagination(main, tokenizer_of(main), backbone, codes, eps, c.image_episodes, fs::path(c.out) / ("imagination_" + name + ".png"));
    }
    std::cerr << "\n";
  }
  // Every episode of a variant over all datasets, weighted by episode (the split as a whole).
  if (datasets.size() > 1) {
    json pooled = json::object();
    for (auto it = metrics.begin(); it != metrics.end(); ++it)
      for (auto v = it.value().begin(); v != it.value().end(); ++v) {
        if (v.key() == "imagination") continue;
        json& p = pooled[v.key()];
        if (p.is_null()) p = json::object();
        const double n = v.value()["episodes"].get<double>();
        p["episodes"] = p.value("episodes", 0) + static_cast<int>(n);
        for (const char* k : {"sr", "ate", "rpe_translation", "rpe_rotation", "final_distance", "stopped", "seconds_per_trajectory",
                              "collisions_per_episode"})
          if (v.value().contains(k)) p[std::string("sum_") + k] = p.value(std::string("sum_") + k, 0.0) + n * v.value()[k].get<double>();
      }
    for (auto v = pooled.begin(); v != pooled.end(); ++v) {
      json out = {{"episodes", v.value()["episodes"]}};
      const double n = v.value()["episodes"].get<double>();
      for (auto f = v.value().begin(); f != v.value().end(); ++f)
        if (f.key().rfind("sum_", 0) == 0) out[f.key().substr(4)] = n > 0 ? f.value().get<double>() / n : 0.0;
      v.value() = out;
    }
    metrics["pooled"] = pooled;
  }
  // Markdown table.
  std::ostringstream md;
  md << "| dataset | variant | episodes | SR | stopped | ATE (m) | RPE trans (m) | RPE rot | final distance (m) | s / trajectory |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n";
  for (auto it = metrics.begin(); it != metrics.end(); ++it)
    for (auto v = it.value().begin(); v != it.value().end(); ++v) {
      if (v.key() == "imagination") continue;
      const json& m = v.value();
      md << std::fixed << std::setprecision(3) << "| " << it.key() << " | " << v.key() << " | " << m["episodes"].get<int>() << " | "
         << m["sr"].get<double>() << " | " << m["stopped"].get<double>() << " | " << m["ate"].get<double>() << " | "
         << m["rpe_translation"].get<double>() << " | " << m["rpe_rotation"].get<double>() << " | " << m["final_distance"].get<double>()
         << " | " << m["seconds_per_trajectory"].get<double>() << " |\n";
    }
  if (c.image_episodes > 0)
    md << "\n| dataset | frames | SSIM 1-step | PSNR 1-step | SSIM @5 | PSNR @5 | tokenizer SSIM | tokenizer PSNR |\n|---|---|---|---|---|---|---|---|\n";
  for (auto it = metrics.begin(); it != metrics.end(); ++it) {
    if (!it.value().contains("imagination")) continue;
    const json& im = it.value()["imagination"];
    md << std::fixed << std::setprecision(3) << "| " << it.key() << " | " << im["frames"].get<int>() << " | " << im["ssim_1"].get<double>()
       << " | " << im["psnr_1"].get<double>() << " | " << (im.contains("ssim_5") ? im["ssim_5"].get<double>() : 0.0) << " | "
       << (im.contains("psnr_5") ? im["psnr_5"].get<double>() : 0.0) << " | " << im["tokenizer_ssim"].get<double>() << " | "
       << im["tokenizer_psnr"].get<double>() << " |\n";
  }
  write_json_file(fs::path(c.out) / "metrics.json", metrics);
  // What produced these numbers, next to them.
  write_json_file(fs::path(c.out) / "settings.json",
                  {{"model", c.model}, {"baseline", c.baseline}, {"predict_both", c.predict_both}, {"data", c.data}, {"max_steps", c.max_steps}, {"task_steps", c.task_steps},
                   {"max_episodes", c.max_episodes}, {"test_fraction", c.test_fraction}, {"split_seed", c.split_seed},
                   {"training_split", c.training_split}, {"stop_threshold", main.stop_threshold},
                   {"bin_choice", worldmodel::to_string(main.bin_choice)}});
  write_file_atomically(fs::path(c.out) / "table.md", [&](std::ostream& o) { o << md.str(); });
  return metrics;
}

}  // namespace uniwm::planner
