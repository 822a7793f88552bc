#include "planner/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <numeric>
#include <random>

#include "planner/image_pixel_map.h"
#include "planner/sample_stream.h"
#include "planner/sim_views.h"
#include "worldmodel/peft_adapter.h"
#include "worldmodel/atomic_write.h"
#include "worldmodel/backprop.h"
#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/codebook_embeddings.h"
#include "worldmodel/json_file.h"
#include "worldmodel/error.h"
#include "worldmodel/transformer.h"

namespace uniwm::planner {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace worldmodel;

TrainConfig TrainConfig::read(const fs::path& path) {
  return from_json(read_json_file(path, "training config"), path.string());
}

ModelConfig TrainConfig::new_model_config(int vocab_size) const {
  json mc = model;
  mc["vocab_size"] = vocab_size;
  for (const char* f : {"hidden_size", "intermediate_size", "num_hidden_layers", "num_attention_heads"})
    if (!mc.contains(f)) throw Error("train: field 'model." + std::string(f) + "' is missing");
  if (!mc.contains("max_position_embeddings")) mc["max_position_embeddings"] = 1024;
  return ModelConfig::from_json(mc, "train config model");
}

bool is_world_draw(double planner_share, int b) {
  const double s = 1.0 - planner_share;
  return std::floor((b + 1) * s) > std::floor(b * s);
}

TrainConfig TrainConfig::from_json(const json& j, const std::string& where) {
  if (!j.is_object()) throw Error(where + ": training config is not a JSON object");
  reject_unknown_keys(j, {"data", "test_fraction", "split_seed", "image_tokenizer", "tokenizer", "model", "prompt_template", "text_vocab",
                          "steps", "batch", "optimizer", "loss", "augment", "distance", "planner_only", "roles", "step_strategy", "world_anchor", "planner_outcome", "planner_outcome_at_goal", "world_target_at_goal", "lora",
                          "init_from", "planner_share", "seed", "threads", "compute", "out", "checkpoint_every", "memory", "image_embeddings",
                          "image_pixel_map_lr"},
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
      reject_unknown_keys(l, {"plan", "world", "label_smoothing", "stop_decision", "stop_vs_move", "turn_sign", "turn_threshold", "lateral_sign",
                               "lateral_threshold", "image_code_ce", "changed_code_weight", "action_bin_sigma"},
                        where, "loss");
      c.loss.plan = l.value("plan", c.loss.plan);
      c.loss.world = l.value("world", c.loss.world);
      c.loss.label_smoothing = l.value("label_smoothing", c.loss.label_smoothing);
      c.loss.stop_decision = l.value("stop_decision", c.loss.stop_decision);
      c.loss.stop_vs_move = l.value("stop_vs_move", c.loss.stop_vs_move);
      c.loss.turn_sign = l.value("turn_sign", c.loss.turn_sign);
      c.loss.turn_threshold = l.value("turn_threshold", c.loss.turn_threshold);
      c.loss.lateral_sign = l.value("lateral_sign", c.loss.lateral_sign);
      c.loss.lateral_threshold = l.value("lateral_threshold", c.loss.lateral_threshold);
      c.loss.image_code_ce = l.value("image_code_ce", c.loss.image_code_ce);
      c.loss.changed_code_weight = l.value("changed_code_weight", c.loss.changed_code_weight);
      c.loss.action_bin_sigma = l.value("action_bin_sigma", c.loss.action_bin_sigma);
    }
    if (j.contains("augment")) c.augment = Augmentation::from_json(j["augment"], where);
    c.distance = j.value("distance", c.distance);
    c.planner_only = j.value("planner_only", c.planner_only);
    c.planner_share = j.value("planner_share", c.planner_share);
    c.roles = j.value("roles", c.roles);
    if (j.contains("step_strategy")) c.step_strategy = step_strategy_from(j["step_strategy"].get<std::string>(), where + ": field 'step_strategy'");
    if (j.contains("world_anchor")) c.world_anchor = world_anchor_from(j["world_anchor"].get<std::string>(), where + ": field 'world_anchor'");
    c.planner_outcome = j.value("planner_outcome", c.planner_outcome);
    c.planner_outcome_at_goal = j.value("planner_outcome_at_goal", c.planner_outcome_at_goal);
    c.world_target_at_goal = j.value("world_target_at_goal", c.world_target_at_goal);
    if (j.contains("lora") && !j["lora"].is_null()) {
      LoraConfig lc;
      reject_unknown_keys(j["lora"], {"rank", "alpha", "adapt_o_proj"}, where, "lora");
      lc.rank = j["lora"].value("rank", lc.rank);
      lc.alpha = j["lora"].value("alpha", lc.alpha);
      lc.adapt_o_proj = j["lora"].value("adapt_o_proj", lc.adapt_o_proj);
      c.lora = lc;
    }
    c.init_from = j.value("init_from", c.init_from);
    c.image_embeddings = j.value("image_embeddings", c.image_embeddings);
    c.image_pixel_map_lr = j.value("image_pixel_map_lr", c.image_pixel_map_lr);
    c.seed = j.value("seed", c.seed);
    c.threads = j.value("threads", c.threads);
    if (j.contains("compute")) c.compute = parse_matmul_precision(j["compute"].get<std::string>(), where + ": field 'compute'");
    c.checkpoint_every = j.value("checkpoint_every", c.checkpoint_every);
    if (j.contains("memory")) c.memory = memory::MemoryConfig::from_json(j["memory"], where);
  } catch (const json::exception& e) {
    throw Error(where + ": " + e.what());
  }
  if (c.data.empty()) throw Error(where + ": field 'data' lists no dataset");
  if (c.steps < 1 || c.batch < 1) throw Error(where + ": 'steps' and 'batch' must be positive");
  if (c.roles != "both" && c.roles != "planner" && c.roles != "world")
    throw Error(where + ": field 'roles' must be both, planner or world");
  if (!(c.planner_share > 0.0 && c.planner_share < 1.0))
    throw Error(where + ": field 'planner_share' must be above 0 and below 1, got " + std::to_string(c.planner_share) +
                " (use 'roles' to train one role alone)");
  if (c.planner_only && c.roles == "world") throw Error(where + ": 'planner_only' (the direct policy) cannot train the world role");
  if (c.step_strategy == StepStrategy::PredictBoth && (c.planner_only || c.roles != "both"))
    throw Error(where + ": field 'step_strategy' predict_both trains both roles in one sample; it cannot go with 'planner_only' or 'roles' " + c.roles);
  if (c.planner_outcome && (c.step_strategy != StepStrategy::Interleave || c.planner_only || c.roles != "both"))
    throw Error(where + ": field 'planner_outcome' adds the next view to interleave's planner samples; it cannot go with 'step_strategy' " +
                to_string(c.step_strategy) + ", 'planner_only' or 'roles' " + c.roles);
  if (!c.planner_outcome_at_goal && !c.planner_outcome)
    throw Error(where + ": field 'planner_outcome_at_goal' is false but 'planner_outcome' is off: it chooses which planner samples carry an outcome");
  if (!c.world_target_at_goal && (c.step_strategy != StepStrategy::Interleave || c.planner_only || c.roles == "planner"))
    throw Error(where + ": field 'world_target_at_goal' is false but this config trains no world-model samples (step_strategy " +
                to_string(c.step_strategy) + ", roles " + c.roles + (c.planner_only ? ", planner_only" : "") + ")");
  if (c.distance != "euclidean" && c.distance != "squared") throw Error(where + ": field 'distance' must be euclidean or squared");
  for (const auto& [name, value] : {std::pair<const char*, float>{"plan", c.loss.plan}, {"world", c.loss.world}, {"label_smoothing", c.loss.label_smoothing},
                                    {"stop_decision", c.loss.stop_decision}, {"stop_vs_move", c.loss.stop_vs_move}, {"turn_sign", c.loss.turn_sign},
                                    {"turn_threshold", c.loss.turn_threshold}, {"lateral_sign", c.loss.lateral_sign},
                                    {"lateral_threshold", c.loss.lateral_threshold}, {"image_code_ce", c.loss.image_code_ce},
                                    {"changed_code_weight", c.loss.changed_code_weight}, {"action_bin_sigma", c.loss.action_bin_sigma}})
    if (!std::isfinite(value) || value < 0) throw Error(where + ": field 'loss." + name + "' must be a finite number >= 0, got " + std::to_string(value));
  if (!(c.loss.changed_code_weight > 0)) throw Error(where + ": field 'loss.changed_code_weight' must be > 0");
  if (c.image_embeddings != "random" && c.image_embeddings != "codebook")
    throw Error(where + ": field 'image_embeddings' must be random or codebook, got '" + c.image_embeddings + "'");
  if (c.image_embeddings != "random" && !c.init_from.empty())
    throw Error(where + ": field 'image_embeddings' sets up a new model; it cannot go with 'init_from' " + c.init_from);
  if (!std::isfinite(c.image_pixel_map_lr) || c.image_pixel_map_lr < 0)
    throw Error(where + ": field 'image_pixel_map_lr' must be a finite number >= 0, got " + std::to_string(c.image_pixel_map_lr));
  if (c.image_pixel_map_lr > 0 && c.lora) throw Error(where + ": field 'image_pixel_map_lr' trains embed_tokens; it cannot go with 'lora'");
  if (c.lora && c.init_from.empty()) throw Error(where + ": LoRA training needs 'init_from' (a base model folder)");
  check_world_anchor(c.world_anchor, parse_prompt_template(c.prompt_template), c.step_strategy, where);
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
            {"loss", {{"plan", loss.plan}, {"world", loss.world}, {"label_smoothing", loss.label_smoothing}, {"stop_decision", loss.stop_decision}, {"stop_vs_move", loss.stop_vs_move}, {"turn_sign", loss.turn_sign}, {"turn_threshold", loss.turn_threshold}, {"lateral_sign", loss.lateral_sign}, {"lateral_threshold", loss.lateral_threshold}, {"image_code_ce", loss.image_code_ce}, {"changed_code_weight", loss.changed_code_weight}, {"action_bin_sigma", loss.action_bin_sigma}}},
            {"augment", augment.to_json()}, {"distance", distance}, {"planner_only", planner_only}, {"planner_share", planner_share}, {"roles", roles}, {"step_strategy", to_string(step_strategy)}, {"world_anchor", to_string(world_anchor)}, {"planner_outcome", planner_outcome}, {"planner_outcome_at_goal", planner_outcome_at_goal}, {"world_target_at_goal", world_target_at_goal}, {"init_from", init_from}, {"image_embeddings", image_embeddings}, {"image_pixel_map_lr", image_pixel_map_lr}, {"seed", seed},
            {"threads", threads}, {"compute", worldmodel::to_string(compute)}, {"out", out}, {"checkpoint_every", checkpoint_every}, {"memory", memory.to_json()}};
  j["lora"] = lora ? json{{"rank", lora->rank}, {"alpha", lora->alpha}, {"adapt_o_proj", lora->adapt_o_proj}} : json(nullptr);
  return j;
}

std::vector<dataset::Episode> split_episodes(const std::vector<std::string>& data, double test_fraction, std::uint64_t seed,
                                             bool test) {
  std::vector<dataset::Episode> out;
  for (const auto& d : data) {
    // Split by trajectory, then cut into tasks (benchmark v2): a trajectory's tasks stay on its side.
    std::vector<dataset::Episode> side;
    for (auto& e : dataset::load_episodes(d))
      if (dataset::in_test_split(e.trajectory, test_fraction, seed) == test) side.push_back(std::move(e));
    for (auto& e : episodes_as_tasks(d, std::move(side))) out.push_back(std::move(e));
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

// A fine-tune or a resumed run keeps its base model's prompt template, except that
// 'compact_pose' may take a compact model on (the same words, another pose in the pose slot).
void adopt_prompt_template(const TrainConfig& c, ModelBundle& bundle, const std::string& base) {
  if (parse_prompt_template(c.prompt_template) != PromptTemplate::CompactPose || bundle.prompt_template == PromptTemplate::CompactPose) return;
  if (bundle.prompt_template != PromptTemplate::Compact)
    throw Error("train: field 'prompt_template' is compact_pose, which fine-tunes a compact model only; " + base +
                " uses the " + to_string(bundle.prompt_template) + " template");
  bundle.prompt_template = PromptTemplate::CompactPose;
}

void write_state(const fs::path& dir, int step, const TrainConfig& c, bool merged) {
  write_file_atomically(dir / "trainer_state.json",
                        [&](std::ostream& o) { o << json{{"step", step}, {"seed", c.seed}, {"lora_merged", merged}}.dump() << "\n"; });
}

}  // namespace

namespace {

// A new model: the image tokenizer given or learnt on the training frames, a text tokenizer
// learnt on the prompts' words, the vocabulary of both, random weights from the seed.
ModelBundle new_model(const TrainConfig& c, const std::vector<dataset::Episode>& train_eps) {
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
  const ModelConfig config = c.new_model_config(vocab.size());
  ModelBundle b{std::move(vocab), std::move(text), images, std::make_unique<Model>(Model::random(config, c.seed))};
  if (c.image_embeddings == "codebook") init_image_rows_from_codebook(*b.model, b.vocab, images->codebook(), c.seed);
  b.prompt_template = t;
  b.memory = c.memory;
  if (b.memory.layers.empty()) b.memory.layers = memory::spread_layers(config.num_hidden_layers, 5);
  return b;
}

// What is trained (the model's weights, or LoRA adapters on it), its optimizer and where a
// resumed run stands.
struct TrainingState {
  std::optional<LoraAdapters> lora;
  std::optional<AdamW> optimizer;
  // An Anole folder's LoRA run also trains lm_head whole (the official fine-tune's
  // modules_to_save): its values (the model reads them in place), gradient and optimizer.
  std::optional<ParameterSet> head, head_grads;
  std::optional<MatrixMap> head_grad_view;
  std::optional<AdamW> head_optimizer;
  std::optional<ImagePixelMap> pixel_map;
  int start_step = 0;
  bool finished = false;  // a LoRA run that merged and exported already
  ParameterSet& trained(ModelBundle& b) { return lora ? lora->params() : b.model->weights(); }
};

constexpr const char* kHead = "lm_head.weight";
constexpr const char* kHeadOptimizer = "optimizer_lm_head.safetensors";

// lm_head as a trainable tensor the model reads where it lies.
void train_head(TrainingState& s, Model& model, const AdamWConfig& optimizer) {
  const WeightMatrix current = model.matrix(kHead);
  s.head.emplace();
  s.head->declare(kHead, {current.rows(), current.cols()});
  s.head->allocate();
  MatrixMap values = s.head->matrix(kHead);
  for (Eigen::Index r = 0; r < current.rows(); ++r) current.row_to(r, values.row(r).data());
  model.replace_matrices({{kHead, ConstMatrixMap(values.data(), values.rows(), values.cols())}}, nullptr, "trained lm_head");
  s.head_grads.emplace(s.head->zeros_like());
  s.head_grad_view.emplace(s.head_grads->matrix(kHead));
  s.head_optimizer.emplace(*s.head, optimizer);
}

// A resumed run continues the checkpoint in `out`: a config asking for another architecture
// is refused at once, naming the field, instead of silently training the old one.
void check_same_architecture(const TrainConfig& c, const fs::path& out) {
  const json saved = read_json_file(out / "config.json", "resumed model config");
  for (const auto& [field, wanted] : c.model.items()) {
    if (field == "vocab_size") continue;  // filled in from the data
    if (!saved.contains(field) || saved.at(field) != wanted)
      throw Error("train: resuming " + out.string() + ": its checkpoint has model." + field + " = " +
                  (saved.contains(field) ? saved.at(field).dump() : std::string("(none)")) + ", the config asks for " + wanted.dump() +
                  " (another architecture: train into a new 'out')");
  }
}

TrainingState training_state(const TrainConfig& c, ModelBundle& bundle, bool resume, const fs::path& out, bool anole) {
  TrainingState s;
  if (c.lora) s.lora.emplace(bundle.model->config(), *c.lora);
  if (resume) {
    const json state = read_json_file(out / "trainer_state.json", "trainer state");
    s.start_step = state.at("step").get<int>();
    s.finished = state.value("lora_merged", false);
    if (s.finished) return s;
    if (s.lora) s.lora.emplace(PeftAdapter::load(out, bundle.model->config()).lora());
  }
  s.optimizer.emplace(s.trained(bundle), c.optimizer);
  if (resume) s.optimizer->load(out / "optimizer.safetensors");
  if (anole) {
    train_head(s, *bundle.model, c.optimizer);
    if (resume) s.head_optimizer->load(out / kHeadOptimizer);
  }
  if (c.image_pixel_map_lr > 0) {
    AdamWConfig map_optimizer = c.optimizer;
    map_optimizer.lr = static_cast<float>(c.image_pixel_map_lr);
    s.pixel_map.emplace(bundle.images->codebook(), bundle.vocab.image(), bundle.model->config().hidden_size, map_optimizer);
    if (resume) s.pixel_map->load(out);
  }
  return s;
}

struct BatchLosses {
  double plan = 0, world = 0;
  int plan_n = 0, world_n = 0;
  long tokens = 0;
};

// One optimizer step's gradients: planner and world-model draws as is_world_draw spreads them.
BatchLosses accumulate_batch(const TrainConfig& c, SampleStream& stream, const Transformer& transformer, TrainingState& st,
                             ParameterSet& grads, int step) {
  BatchLosses l;
  for (int b = 0; b < c.batch; ++b) {
    const long k = static_cast<long>(step) * c.batch + b;
    const bool world = !stream.has_planner_samples() || (stream.has_world_samples() && is_world_draw(c.planner_share, b));
    const TrainingSequence seq = stream.next(k, world);
    const auto v = forward_backward(transformer, st.lora ? &*st.lora : nullptr, seq.tokens, seq.loss,
                                    st.lora ? Gradients{nullptr, &grads, st.head_grad_view ? &*st.head_grad_view : nullptr}
                                            : Gradients{&grads, nullptr});
    // L_world is the codebook terms and the image codes' cross-entropy, L_plan the rest (a
    // predict-both sample carries both).
    double world_part = 0;
    for (double term : v.codebook) world_part += term;
    const int image_ids = seq.loss.codebook.empty() ? -1 : seq.loss.codebook.front().ids.offset;
    for (std::size_t i = 0; i < seq.loss.restricted.size(); ++i)
      if (seq.loss.restricted[i].ids.offset == image_ids) world_part += v.restricted.at(i);
    if (!seq.loss.codebook.empty()) {
      l.world += world_part;
      ++l.world_n;
    }
    if (seq.planner) {
      l.plan += v.total - world_part;
      ++l.plan_n;
    }
    l.tokens += static_cast<long>(seq.tokens.size());
  }
  return l;
}

void save_checkpoint(const fs::path& out, const TrainConfig& c, const ModelBundle& bundle, const TrainingState& st, int step) {
  // In PEFT's layout (adapter_config.json + adapter_model.safetensors), so PEFT loads it. An
  // Anole folder's adapter is the whole result: with lm_head and the resized embedding saved
  // whole (the official fine-tune's), and no copy of the base.
  if (st.head) {
    PeftAdapter::save(out, *st.lora, c.init_from, bundle.model.get(), {kHead, "model.embed_tokens.weight"});
    st.head_optimizer->save(out / kHeadOptimizer);
  } else {
    if (st.lora) PeftAdapter::save(out, *st.lora, c.init_from);
    bundle.save(out);
  }
  if (st.pixel_map) st.pixel_map->save(out);
  st.optimizer->save(out / "optimizer.safetensors");
  write_state(out, step, c, false);
}

}  // namespace

TrainProgress train(const TrainConfig& c, const std::function<void(const TrainProgress&)>& progress) {
  set_num_threads(c.threads);
  const fs::path out = c.out;
  fs::create_directories(out);
  // Everything that can fail on input fails here, before the long work.
  const auto train_eps = split_episodes(c.data, c.test_fraction, c.split_seed, false);
  if (train_eps.empty()) throw Error("train: no usable training trajectory in " + json(c.data).dump());
  const bool resume = fs::exists(out / "trainer_state.json") && fs::exists(out / "optimizer.safetensors");
  // A Hugging Face Anole folder is fine-tuned as the official code does: LoRA (plus lm_head),
  // the official prompts, the bin tokens' rows added; a resumed run reopens it with its adapter.
  const bool anole = !c.init_from.empty() && is_chameleon_folder(c.init_from);
  if (anole && !c.lora) throw Error("train: 'init_from' " + c.init_from + " is an Anole folder: it is fine-tuned with LoRA only (set 'lora')");
  ModelBundle bundle = anole ? ModelBundle::load(c.init_from, {resume ? out : fs::path(), false, true, c.seed})
                       : resume ? ModelBundle::load(out)
                       : !c.init_from.empty() ? ModelBundle::load(c.init_from)
                                              : new_model(c, train_eps);
  if (resume && !anole) check_same_architecture(c, out);
  if (!anole && (resume || !c.init_from.empty()))
    adopt_prompt_template(c, bundle, resume ? "the resumed model " + out.string() : "'init_from' " + c.init_from);
  bundle.step_length = train_eps.front().step_length;
  bundle.step_strategy = c.step_strategy;
  bundle.world_anchor = c.world_anchor;
  check_world_anchor(bundle.world_anchor, bundle.prompt_template, bundle.step_strategy, "train: the model to train");
  TrainingState st = training_state(c, bundle, resume, out, anole);
  if (st.finished) return TrainProgress{st.start_step, c.steps};
  ParameterSet& trained = st.trained(bundle);
  write_json_file(out / "train_config.json", c.to_json());
  SampleStream stream(c, bundle, train_eps);

  ParameterSet grads = trained.zeros_like();
  TrainProgress p;
  p.steps = c.steps;
  const auto t0 = std::chrono::steady_clock::now();
  long tokens = 0;
  bundle.model->set_matmul_precision(c.compute);
  const Transformer transformer(*bundle.model);  // weights resolved once; updated in place by the optimizer
  for (int step = st.start_step; step < c.steps; ++step) {
    zero(grads);
    const BatchLosses l = accumulate_batch(c, stream, transformer, st, grads, step);
    scale_in_place(grads, 1.0f / static_cast<float>(c.batch));
    st.optimizer->step(trained, grads);
    if (st.pixel_map) st.pixel_map->step(grads, trained);
    if (st.head) {
      scale_in_place(*st.head_grads, 1.0f / static_cast<float>(c.batch));
      st.head_optimizer->step(*st.head, *st.head_grads);
      zero(*st.head_grads);
    }
    tokens += l.tokens;
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    p.step = step + 1;
    p.plan_loss = l.plan_n ? l.plan / l.plan_n : 0;
    p.world_loss = l.world_n ? l.world / l.world_n : 0;
    p.tokens_per_second = tokens / std::max(secs, 1e-9);
    p.eta_seconds = secs / (step + 1 - st.start_step) * (c.steps - step - 1);
    if (progress) progress(p);
    if ((step + 1) % c.checkpoint_every == 0 || step + 1 == c.steps) save_checkpoint(out, c, bundle, st, step + 1);
  }
  // An Anole folder's adapter is the result as checkpointed (`--model BASE --adapter OUT`); a
  // later run with more steps continues it.
  if (st.lora && !st.head) {
    st.lora->merge_into(*bundle.model);  // export: the merged model is what inference loads
    bundle.save(out);
    write_state(out, c.steps, c, true);
  }
  return p;
}

}  // namespace uniwm::planner
