#include "planner/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <numeric>
#include <random>

#include "planner/sim_views.h"
#include "worldmodel/atomic_write.h"
#include "worldmodel/backprop.h"
#include "worldmodel/json_file.h"
#include "worldmodel/error.h"
#include "worldmodel/transformer.h"

namespace uniwm::planner {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace worldmodel;

TrainConfig TrainConfig::from_json(const json& j, const std::string& where) {
  if (!j.is_object()) throw Error(where + ": training config is not a JSON object");
  reject_unknown_keys(j, {"data", "test_fraction", "split_seed", "image_tokenizer", "tokenizer", "model", "prompt_template", "text_vocab",
                          "steps", "batch", "optimizer", "loss", "augment", "distance", "planner_only", "roles", "step_strategy", "lora",
                          "init_from", "seed", "threads", "out", "checkpoint_every", "memory"},
                      where);
  TrainConfig c;
  try {
    c.data = j.at("data").get<std::vector<std::string>>();
    c.out = j.at("out").get<std::string>();
    c.test_fraction = j.value("test_fraction", c.test_fraction);
    c.split_seed = j.value("split_seed", c.split_seed);
    c.image_tokenizer = j.value("image_tokenizer", c.image_tokenizer);
    if (j.contains("tokenizer")) {
      const json& t = j["tokenizer"];
      reject_unknown_keys(t, {"image_size", "patch_size", "codebook_size", "kmeans_iterations", "seed"}, where, "tokenizer");
      c.tokenizer.image_size = t.value("image_size", c.tokenizer.image_size);
      c.tokenizer.patch_size = t.value("patch_size", c.tokenizer.patch_size);
      c.tokenizer.codebook_size = t.value("codebook_size", c.tokenizer.codebook_size);
      c.tokenizer.kmeans_iterations = t.value("kmeans_iterations", c.tokenizer.kmeans_iterations);
      c.tokenizer.seed = t.value("seed", c.tokenizer.seed);
    }
    c.model = j.value("model", json::object());
    c.prompt_template = j.value("prompt_template", c.prompt_template);
    c.text_vocab = j.value("text_vocab", c.text_vocab);
    c.steps = j.value("steps", c.steps);
    c.batch = j.value("batch", c.batch);
    if (j.contains("optimizer")) {
      const json& o = j["optimizer"];
      reject_unknown_keys(o, {"lr", "beta1", "beta2", "eps", "weight_decay", "clip_norm", "warmup_steps", "min_lr_ratio"}, where, "optimizer");
      c.optimizer.lr = o.value("lr", c.optimizer.lr);
      c.optimizer.beta1 = o.value("beta1", c.optimizer.beta1);
      c.optimizer.beta2 = o.value("beta2", c.optimizer.beta2);
      c.optimizer.eps = o.value("eps", c.optimizer.eps);
      c.optimizer.weight_decay = o.value("weight_decay", c.optimizer.weight_decay);
      c.optimizer.clip_norm = o.value("clip_norm", c.optimizer.clip_norm);
      c.optimizer.warmup_steps = o.value("warmup_steps", c.optimizer.warmup_steps);
      c.optimizer.min_lr_ratio = o.value("min_lr_ratio", c.optimizer.min_lr_ratio);
    }
    if (j.contains("loss")) {
      const json& l = j["loss"];
      reject_unknown_keys(l, {"plan", "world", "label_smoothing", "stop_decision", "stop_vs_move", "turn_sign", "turn_threshold"}, where, "loss");
      c.loss.plan = l.value("plan", c.loss.plan);
      c.loss.world = l.value("world", c.loss.world);
      c.loss.label_smoothing = l.value("label_smoothing", c.loss.label_smoothing);
      c.loss.stop_decision = l.value("stop_decision", c.loss.stop_decision);
      c.loss.stop_vs_move = l.value("stop_vs_move", c.loss.stop_vs_move);
      c.loss.turn_sign = l.value("turn_sign", c.loss.turn_sign);
      c.loss.turn_threshold = l.value("turn_threshold", c.loss.turn_threshold);
    }
    if (j.contains("augment")) c.augment = Augmentation::from_json(j["augment"], where);
    c.distance = j.value("distance", c.distance);
    c.planner_only = j.value("planner_only", c.planner_only);
    c.roles = j.value("roles", c.roles);
    if (j.contains("step_strategy")) c.step_strategy = step_strategy_from(j["step_strategy"].get<std::string>(), where + ": field 'step_strategy'");
    if (j.contains("lora") && !j["lora"].is_null()) {
      LoraConfig lc;
      reject_unknown_keys(j["lora"], {"rank", "alpha", "adapt_o_proj"}, where, "lora");
      lc.rank = j["lora"].value("rank", lc.rank);
      lc.alpha = j["lora"].value("alpha", lc.alpha);
      lc.adapt_o_proj = j["lora"].value("adapt_o_proj", lc.adapt_o_proj);
      c.lora = lc;
    }
    c.init_from = j.value("init_from", c.init_from);
    c.seed = j.value("seed", c.seed);
    c.threads = j.value("threads", c.threads);
    c.checkpoint_every = j.value("checkpoint_every", c.checkpoint_every);
    if (j.contains("memory")) c.memory = memory::MemoryConfig::from_json(j["memory"], where);
  } catch (const json::exception& e) {
    throw Error(where + ": " + e.what());
  }
  if (c.data.empty()) throw Error(where + ": field 'data' lists no dataset");
  if (c.steps < 1 || c.batch < 1) throw Error(where + ": 'steps' and 'batch' must be positive");
  if (c.roles != "both" && c.roles != "planner" && c.roles != "world")
    throw Error(where + ": field 'roles' must be both, planner or world");
  if (c.planner_only && c.roles == "world") throw Error(where + ": 'planner_only' (the direct policy) cannot train the world role");
  if (c.step_strategy == StepStrategy::PredictBoth && (c.planner_only || c.roles != "both"))
    throw Error(where + ": field 'step_strategy' predict_both trains both roles in one sample; it cannot go with 'planner_only' or 'roles' " + c.roles);
  if (c.distance != "euclidean" && c.distance != "squared") throw Error(where + ": field 'distance' must be euclidean or squared");
  if (c.lora && c.init_from.empty()) throw Error(where + ": LoRA training needs 'init_from' (a base model folder)");
  parse_prompt_template(c.prompt_template);
  c.optimizer.total_steps = c.steps;
  return c;
}

json TrainConfig::to_json() const {
  json j = {{"data", data}, {"test_fraction", test_fraction}, {"split_seed", split_seed}, {"image_tokenizer", image_tokenizer},
            {"tokenizer", {{"image_size", tokenizer.image_size}, {"patch_size", tokenizer.patch_size},
                           {"codebook_size", tokenizer.codebook_size}, {"kmeans_iterations", tokenizer.kmeans_iterations},
                           {"seed", tokenizer.seed}}},
            {"model", model}, {"prompt_template", prompt_template}, {"text_vocab", text_vocab}, {"steps", steps}, {"batch", batch},
            {"optimizer", {{"lr", optimizer.lr}, {"beta1", optimizer.beta1}, {"beta2", optimizer.beta2}, {"eps", optimizer.eps},
                           {"weight_decay", optimizer.weight_decay}, {"clip_norm", optimizer.clip_norm},
                           {"warmup_steps", optimizer.warmup_steps}, {"min_lr_ratio", optimizer.min_lr_ratio}}},
            {"loss", {{"plan", loss.plan}, {"world", loss.world}, {"label_smoothing", loss.label_smoothing}, {"stop_decision", loss.stop_decision}, {"stop_vs_move", loss.stop_vs_move}, {"turn_sign", loss.turn_sign}, {"turn_threshold", loss.turn_threshold}}},
            {"augment", augment.to_json()}, {"distance", distance}, {"planner_only", planner_only}, {"roles", roles}, {"step_strategy", to_string(step_strategy)}, {"init_from", init_from}, {"seed", seed},
            {"threads", threads}, {"out", out}, {"checkpoint_every", checkpoint_every}, {"memory", memory.to_json()}};
  j["lora"] = lora ? json{{"rank", lora->rank}, {"alpha", lora->alpha}, {"adapt_o_proj", lora->adapt_o_proj}} : json(nullptr);
  return j;
}

std::vector<dataset::Episode> split_episodes(const std::vector<std::string>& data, double test_fraction, std::uint64_t seed,
                                             bool test) {
  std::vector<dataset::Episode> out;
  for (const auto& d : data) {
    for (auto& e : dataset::load_episodes(d))
      if (dataset::in_test_split(e.trajectory, test_fraction, seed) == test) out.push_back(std::move(e));
  }
  return out;
}

namespace {

// Text the prompts will contain, for the text tokenizer: task words and formatted poses.
std::string prompt_corpus(const std::vector<dataset::Episode>& episodes, PromptTemplate t) {
  std::string s = "act see Stop ";
  for (const auto& e : episodes) s += format_pose({e.poses[0].x, e.poses[0].y, e.poses[0].yaw}, t) + "\n";
  return s;
}

void write_state(const fs::path& dir, int step, const TrainConfig& c, bool merged) {
  write_file_atomically(dir / "trainer_state.json",
                        [&](std::ostream& o) { o << json{{"step", step}, {"seed", c.seed}, {"lora_merged", merged}}.dump() << "\n"; });
}

}  // namespace

TrainProgress train(const TrainConfig& c, const std::function<void(const TrainProgress&)>& progress) {
  set_num_threads(c.threads);
  const fs::path out = c.out;
  fs::create_directories(out);
  // Everything that can fail on input fails here, before the long work.
  auto train_eps = split_episodes(c.data, c.test_fraction, c.split_seed, false);
  if (train_eps.empty()) throw Error("train: no usable training trajectory in " + json(c.data).dump());
  const bool resume = fs::exists(out / "trainer_state.json") && fs::exists(out / "optimizer.safetensors");
  ModelBundle bundle = [&]() -> ModelBundle {
    if (resume) return ModelBundle::load(out);
    if (!c.init_from.empty()) return ModelBundle::load(c.init_from);
    std::shared_ptr<const ImageTokenizer> images;
    if (!c.image_tokenizer.empty()) {
      images = load_image_tokenizer(c.image_tokenizer);
    } else {
      std::vector<cv::Mat> frames;
      for (const auto& e : train_eps)
        for (const auto& f : e.frames) frames.push_back(read_image(f));
      images = std::make_shared<PatchVqTokenizer>(PatchVqTokenizer::train(frames, c.tokenizer));
    }
    const PromptTemplate t = parse_prompt_template(c.prompt_template);
    BpeTokenizer text = BpeTokenizer::train(prompt_corpus(train_eps, t), c.text_vocab);
    Vocabulary vocab = Vocabulary::compose(text.vocab_size(), images->codebook_size());
    json mc = c.model;
    mc["vocab_size"] = vocab.size();
    for (const char* f : {"hidden_size", "intermediate_size", "num_hidden_layers", "num_attention_heads"})
      if (!mc.contains(f)) throw Error("train: field 'model." + std::string(f) + "' is missing");
    if (!mc.contains("max_position_embeddings")) mc["max_position_embeddings"] = 1024;
    const ModelConfig config = ModelConfig::from_json(mc, "train config model");
    ModelBundle b{std::move(vocab), std::move(text), images, std::make_unique<Model>(Model::random(config, c.seed))};
    b.prompt_template = t;
    b.memory = c.memory;
    if (b.memory.layers.empty()) b.memory.layers = memory::spread_layers(config.num_hidden_layers, 5);
    return b;
  }();
  bundle.step_length = train_eps.front().step_length;
  bundle.step_strategy = c.step_strategy;
  std::optional<LoraAdapters> lora;
  if (c.lora) lora.emplace(bundle.model->config(), *c.lora);
  ParameterSet& params = lora ? lora->params() : bundle.model->weights();
  AdamW opt(params, c.optimizer);
  int start_step = 0;
  bool merged = false;
  if (resume) {
    const json state = read_json_file(out / "trainer_state.json", "trainer state");
    start_step = state.at("step").get<int>();
    merged = state.value("lora_merged", false);
    if (merged) return TrainProgress{start_step, c.steps};  // finished and exported already
    if (lora) lora.emplace(LoraAdapters::load(out / "adapter_model.safetensors", bundle.model->config()));
    opt = AdamW(lora ? lora->params() : bundle.model->weights(), c.optimizer);
    opt.load(out / "optimizer.safetensors");
  }
  ParameterSet& trained = lora ? lora->params() : bundle.model->weights();
  write_json_file(out / "train_config.json", c.to_json());

  // Samples: planner and world model, drawn alternately from seeded orders per epoch. The
  // whole trajectories form one pool; their relabelled sub-segments another, drawn from with
  // probability augment.subgoal_fraction.
  std::vector<dataset::PlannerSample> plan, plan_sub;
  std::vector<dataset::WorldModelSample> world, world_sub;
  const bool relabel = c.augment.subgoal_fraction > 0.0;
  const bool both_in_one = c.step_strategy == StepStrategy::PredictBoth;
  const bool plans = c.roles != "world", worlds = c.roles != "planner" && !c.planner_only && !both_in_one;
  for (const auto& e : train_eps) {
    if (plans)
      for (const auto& s : dataset::planner_samples(e)) plan.push_back(s);
    if (worlds)
      for (const auto& s : dataset::world_model_samples(e)) world.push_back(s);
    if (!relabel) continue;
    for (const auto& [a, g] : dataset::sub_segments(e)) {
      if (plans)
        for (const auto& s : dataset::planner_samples(e, a, g)) plan_sub.push_back(s);
      if (worlds)
        for (const auto& s : dataset::world_model_samples(e, a, g)) world_sub.push_back(s);
    }
  }
  const RowMatrix distance = codebook_distances(bundle.images->codebook(), c.distance == "squared");
  const auto neighbours = c.augment.perturbs() ? nearest_codes(distance, c.augment.noise_neighbours) : std::vector<std::vector<int>>{};
  CodeCache codes(*bundle.images);
  struct CachedOrder {
    std::size_t n = 0;
    int epoch = -1;
    std::vector<std::size_t> idx;
  };
  std::map<std::uint64_t, CachedOrder> orders;  // one permutation per salt, rebuilt per epoch
  auto pick = [&](std::size_t n, long k, std::uint64_t salt) {  // the k-th draw over repeated epochs
    const int epoch = static_cast<int>(k / static_cast<long>(n));
    CachedOrder& o = orders[salt];
    if (o.n != n || o.epoch != epoch) {
      o.n = n;
      o.epoch = epoch;
      o.idx.resize(n);
      std::iota(o.idx.begin(), o.idx.end(), 0);
      std::mt19937_64 rng(c.seed * 0x9E3779B97F4A7C15ull + static_cast<std::uint64_t>(epoch) * 7919 + salt);
      std::shuffle(o.idx.begin(), o.idx.end(), rng);
    }
    return o.idx[static_cast<std::size_t>(k % static_cast<long>(n))];
  };
  // Per-draw randomness (pool choice, code noise) from the seed and the draw index alone, so a
  // resumed run draws exactly what the uninterrupted one would have.
  auto draw_rng = [&](long k, std::uint64_t salt) {
    return std::mt19937_64(c.seed * 0xD1B54A32D192ED03ull + static_cast<std::uint64_t>(k) * 0x9E3779B97F4A7C15ull + salt);
  };
  auto from_sub_pool = [&](long k, std::uint64_t salt, bool pool_empty) {
    if (!relabel || pool_empty) return false;
    auto rng = draw_rng(k, salt);
    return std::uniform_real_distribution<double>(0.0, 1.0)(rng) < c.augment.subgoal_fraction;
  };
  auto current_override = [&](const dataset::Episode& e, int current, int start, long k, std::uint64_t salt) {
    CurrentOverride o;
    if (!c.augment.perturbs() || current == start) return o;  // the start view is always real
    o.codes = codes.codes(e.frames.at(current));
    auto rng = draw_rng(k, salt);
    perturb_codes(o.codes, neighbours, c.augment.current_code_noise, rng);
    return o;
  };
  // Pose perturbation: the current view from a pose off the recorded one, and the move from
  // there to the next recorded pose as the target (Stop stays Stop: the offset is inside the
  // success radius). Nothing when the draw does not perturb or the offset pose is not free.
  SimViews views(c.data);
  auto off_path_view = [&](dataset::PlannerSample& s, long d) -> std::optional<CurrentOverride> {
    const dataset::Episode& e = *s.episode;
    if (!(c.augment.pose_perturbation > 0.0) || s.current == s.start || !views.covers(e)) return std::nullopt;
    auto rng = draw_rng(d, 41);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    if (!(u(rng) < c.augment.pose_perturbation)) return std::nullopt;
    const double r = c.augment.perturb_position * std::sqrt(u(rng)), angle = 2.0 * M_PI * u(rng);
    const double turn = c.augment.perturb_yaw * (2.0 * u(rng) - 1.0);
    const dataset::Pose2& p = e.poses[static_cast<std::size_t>(s.current)];
    const double L = e.step_length;
    const sim::CameraPose from{p.x * L, p.y * L, p.yaw};
    const sim::CameraPose to{from.x + r * std::cos(angle), from.y + r * std::sin(angle), dataset::wrap_angle(p.yaw + turn)};
    const std::optional<cv::Mat> view = views.render(e, from, to);
    if (!view) return std::nullopt;
    CurrentOverride o{bundle.images->encode(*view)};
    if (c.augment.perturbs()) perturb_codes(o.codes, neighbours, c.augment.current_code_noise, rng);
    if (c.augment.stop_radius > 0.0) relabel_off_path(s, {to.x / L, to.y / L, to.yaw}, c.augment.stop_radius / L);
    else if (!s.stop) s.action = dataset::relative_action({to.x / L, to.y / L, to.yaw}, e.poses[static_cast<std::size_t>(s.current) + 1]);
    return o;
  };
  auto next_sequence = [&](long k, bool use_world) {
    if (use_world) {
      const long d = plan.empty() ? k : k / 2;
      const bool sub = from_sub_pool(d, 12, world_sub.empty());
      const auto& pool = sub ? world_sub : world;
      const auto& s = pool[pick(pool.size(), d, sub ? 22 : 2)];
      return world_sequence(bundle, codes, s, distance, c.loss, current_override(*s.episode, s.current, s.start, d, 32));
    }
    const long d = world.empty() ? k : k / 2;
    const bool sub = from_sub_pool(d, 11, plan_sub.empty());
    const auto& pool = sub ? plan_sub : plan;
    dataset::PlannerSample s = pool[pick(pool.size(), d, sub ? 21 : 1)];
    if (c.augment.stop_contrast > 0.0) {
      auto rng = draw_rng(d, 61);
      std::uniform_real_distribution<double> u(0.0, 1.0);
      if (u(rng) < c.augment.stop_contrast) {
        s.stop = u(rng) < 0.5;
        s.current = s.stop ? s.goal : s.goal - 1;
        s.action = s.stop ? Eigen::Vector3d::Zero() : s.episode->actions[static_cast<std::size_t>(s.goal - 1)];
      }
    }
    if (c.planner_only) return planner_sequence(bundle, codes, s, c.loss, true);
    std::optional<CurrentOverride> off = off_path_view(s, d);
    TrainingSequence seq =
        planner_sequence(bundle, codes, s, c.loss, false, off ? *off : current_override(*s.episode, s.current, s.start, d, 31));
    // Predict both: the move's target is followed by the observation it leads to (an off-path
    // view's move also ends at the next recorded pose).
    if (both_in_one && !s.stop) append_image_target(seq, bundle, codes.codes(s.episode->frames.at(s.current + 1)), distance, c.loss);
    return seq;
  };

  ParameterSet grads = trained.zeros_like();
  TrainProgress p;
  p.steps = c.steps;
  const auto t0 = std::chrono::steady_clock::now();
  long tokens = 0;
  const Transformer transformer(*bundle.model);  // weights resolved once; updated in place by the optimizer
  for (int step = start_step; step < c.steps; ++step) {
    zero(grads);
    double plan_loss = 0, world_loss = 0;
    int plan_n = 0, world_n = 0;
    for (int b = 0; b < c.batch; ++b) {
      const long k = static_cast<long>(step) * c.batch + b;
      const bool use_world = plan.empty() || (!world.empty() && b % 2 == 1);
      const TrainingSequence seq = next_sequence(k, use_world);
      const auto v = forward_backward(transformer, lora ? &*lora : nullptr, seq.tokens, seq.loss,
                                      lora ? Gradients{nullptr, &grads} : Gradients{&grads, nullptr});
      // L_world is the codebook terms, L_plan the rest (a predict-both sample carries both).
      double world_part = 0;
      for (double term : v.codebook) world_part += term;
      if (!seq.loss.codebook.empty()) {
        world_loss += world_part;
        ++world_n;
      }
      if (seq.planner) {
        plan_loss += v.total - world_part;
        ++plan_n;
      }
      tokens += static_cast<long>(seq.tokens.size());
    }
    scale_in_place(grads, 1.0f / static_cast<float>(c.batch));
    opt.step(trained, grads);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    p.step = step + 1;
    p.plan_loss = plan_n ? plan_loss / plan_n : 0;
    p.world_loss = world_n ? world_loss / world_n : 0;
    p.tokens_per_second = tokens / std::max(secs, 1e-9);
    p.eta_seconds = secs / (step + 1 - start_step) * (c.steps - step - 1);
    if (progress) progress(p);
    if ((step + 1) % c.checkpoint_every == 0 || step + 1 == c.steps) {
      if (lora) {
        lora->save(out / "adapter_model.safetensors");
      }
      bundle.save(out);
      opt.save(out / "optimizer.safetensors");
      write_state(out, step + 1, c, false);
    }
  }
  if (lora) {
    lora->merge_into(*bundle.model);  // export: the merged model is what inference loads
    bundle.save(out);
    write_state(out, c.steps, c, true);
  }
  return p;
}

}  // namespace uniwm::planner
