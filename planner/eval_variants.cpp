#include "planner/eval_variants.h"

#include <algorithm>

#include "planner/evaluation.h"
#include "worldmodel/error.h"

namespace uniwm::planner {

using namespace worldmodel;

namespace {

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

}  // namespace

void apply_overrides(ModelBundle& m, const EvalConfig& c, const std::string& who) {
  c.decoding.apply(m.decoding);
  if (m.image_decoding) c.decoding.apply(*m.image_decoding);  // what a command line sets holds for both substeps
  if (c.image_decoding.temperature || c.image_decoding.top_k || c.image_decoding.top_p || c.image_decoding.codes) {
    if (!m.image_decoding) m.image_decoding = m.decoding;
    c.image_decoding.apply(*m.image_decoding);
  }
  c.memory.apply(m.memory);
  try {
    m.decoding.validate("decoding");
    if (m.image_decoding) m.image_decoding->validate("image decoding");
    m.memory.validate("memory");
  } catch (const Error& e) {
    throw UsageError("eval: " + who + ": " + e.what());
  }
  for (int l : m.memory.layers)
    if (l >= m.model->config().num_hidden_layers)
      throw UsageError("eval: " + who + ": memory layer " + std::to_string(l) + " is outside the model's " +
                       std::to_string(m.model->config().num_hidden_layers) + " layers");
}

EvalModels EvalModels::load(const EvalConfig& c) {
  if (c.decoding.stop_threshold && !(*c.decoding.stop_threshold > 0.0 && *c.decoding.stop_threshold < 1.0))
    throw UsageError("eval: --stop-threshold " + std::to_string(*c.decoding.stop_threshold) + " is not inside (0, 1)");
  if (c.decoding.top_p && !(*c.decoding.top_p > 0.0f && *c.decoding.top_p <= 1.0f))
    throw UsageError("eval: --top-p " + std::to_string(*c.decoding.top_p) + " is not inside (0, 1]");
  if (c.image_decoding.top_p && !(*c.image_decoding.top_p > 0.0f && *c.image_decoding.top_p <= 1.0f))
    throw UsageError("eval: --image-top-p " + std::to_string(*c.image_decoding.top_p) + " is not inside (0, 1]");
  ModelLoadOptions load;
  load.adapter = c.adapter;
  load.merge = c.merge_adapter;
  load.matmul = c.matmul;
  load.resident_weights = c.resident_weights;
  EvalModels m{ModelBundle::load(c.model, load)};
  if (!c.baseline.empty()) m.baseline.emplace(ModelBundle::load(c.baseline));
  if (c.pair_planner.empty() != c.pair_world.empty()) throw UsageError("eval: the separate pair needs both a planner and a world model");
  if (!c.pair_planner.empty()) {
    m.pair_planner.emplace(ModelBundle::load(c.pair_planner));
    m.pair_world.emplace(ModelBundle::load(c.pair_world));
    check_pair(*m.pair_planner, *m.pair_world, c.pair_planner, c.pair_world);
  }
  if (!c.predict_both.empty()) {
    m.predict_both.emplace(ModelBundle::load(c.predict_both));
    if (m.predict_both->step_strategy != StepStrategy::PredictBoth)
      throw UsageError("eval: --predict-both " + c.predict_both + " was trained with step_strategy " +
                       to_string(m.predict_both->step_strategy) + " (its uniwm.json), not predict_both");
  }
  // Overrides apply to every model that plans (the pair's world model never decides a move).
  apply_overrides(m.main, c, c.model);
  if (m.baseline) apply_overrides(*m.baseline, c, c.baseline);
  if (m.pair_planner) apply_overrides(*m.pair_planner, c, c.pair_planner);
  if (m.predict_both) apply_overrides(*m.predict_both, c, c.predict_both);
  return m;
}

RolloutConfig rollout_config(const ModelBundle& m, MemoryMode memory, int max_steps) {
  RolloutConfig rc;
  rc.max_steps = max_steps;
  rc.memory = memory;
  rc.memory_config = m.memory;
  rc.decoding = m.decoding;
  rc.image_decoding = m.image_decoding;
  rc.step_strategy = m.step_strategy;
  return rc;
}

std::vector<Variant> build_variants(const EvalConfig& c, const EvalModels& m) {
  if (c.memory_modes.empty()) throw UsageError("eval: --memory names no variant (none, intra, intra+cross)");
  std::vector<Variant> variants;
  for (const auto& mode : c.memory_modes) {
    // A variant's episodes are keyed by its name: one twice would merge them.
    if (std::count(c.memory_modes.begin(), c.memory_modes.end(), mode) > 1) throw UsageError("eval: --memory names '" + mode + "' twice");
    variants.push_back({"uniwm/" + mode, &m.main, rollout_config(m.main, parse_memory_mode(mode), c.max_steps)});
  }
  if (c.closed_loop) {
    Variant v = variants.back();
    v.name += "/closed-loop";
    v.closed_loop = true;
    variants.push_back(v);
  }
  if (m.predict_both) {
    const RolloutConfig rc = rollout_config(*m.predict_both, parse_memory_mode(c.memory_modes.back()), c.max_steps);
    const std::string name = "predict-both/" + memory_mode_name(rc.memory);
    variants.push_back({name, &*m.predict_both, rc});
    if (c.closed_loop) variants.push_back({name + "/closed-loop", &*m.predict_both, rc, true});
  }
  if (m.baseline) {
    RolloutConfig rc = rollout_config(*m.baseline, MemoryMode::None, c.max_steps);
    rc.imagine = false;
    variants.push_back({"direct-policy", &*m.baseline, rc});
  }
  if (m.pair_planner) {
    RolloutConfig rc = rollout_config(*m.pair_planner, MemoryMode::None, c.max_steps);
    rc.step_strategy = StepStrategy::Interleave;
    variants.push_back({"separate-pair", &*m.pair_planner, rc, false, &*m.pair_world});
  }
  for (Variant& v : variants) v.config.reuse_prefixes = c.reuse_prefixes;
  return variants;
}

}  // namespace uniwm::planner
