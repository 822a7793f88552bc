#include "planner/training_sequences.h"

#include <algorithm>
#include <cmath>

#include "planner/action_prompt.h"
#include "worldmodel/error.h"
#include "worldmodel/official_prompt.h"

namespace uniwm::planner {

using namespace worldmodel;

const std::vector<int>& CodeCache::codes(const std::filesystem::path& frame) {
  auto it = cache_.find(frame);
  if (it != cache_.end()) return it->second;
  return cache_[frame] = tokenizer_.encode(read_image(frame));
}

PromptInputs prompt_inputs(CodeCache& codes, const dataset::Episode& e, int start, int goal, int current) {
  PromptInputs in;
  in.start = codes.codes(e.frames.at(start));
  in.goal = codes.codes(e.frames.at(goal));
  in.current = codes.codes(e.frames.at(current));
  in.start_pose = {e.poses.at(start).x, e.poses.at(start).y, e.poses.at(start).yaw};
  in.current_pose = PosePrompt{e.poses.at(current).x, e.poses.at(current).y, e.poses.at(current).yaw};
  return in;
}

namespace {

// The official fine-tune's labels (interleaved_tokenized_dataset.py): the label text as the
// processor tokenizes it, closed by <reserved08706>, every token under the full-vocabulary
// cross-entropy (label smoothing as configured).
void append_official_label(TrainingSequence& seq, const ModelBundle& m, const std::string& label, float weight, const LossWeights& w) {
  std::vector<int> ids = m.text.encode(label);
  ids.push_back(m.vocab.end_of_turn());
  for (int id : ids) {
    seq.loss.cross_entropy.push_back({{{static_cast<int>(seq.tokens.size()) - 1, id, 1.0f}}, weight / static_cast<float>(ids.size()),
                                      w.label_smoothing});
    seq.tokens.push_back(id);
  }
}

// A binary decision on one action dimension's sign, where |value| exceeds the threshold: the
// share of its positive bins against its negative ones, at the position whose logits predict
// that dimension (first + dim). Nothing when the weight is 0.
void add_sign_decision(TrainingSequence& seq, const ModelBundle& m, int first, int dim, double value, float threshold, float weight) {
  if (weight <= 0 || std::abs(value) <= threshold) return;
  const Segment bins = m.vocab.action_dim(dim);
  const int half = bins.size / 2;  // [positive bins][negative bins], see ActionBinTokenizer::local_id
  seq.loss.decisions.push_back({Segment{bins.offset, half}, Segment{bins.offset + half, half}, {{first + dim, value > 0, 1.0f}}, weight});
}

// The targets of one action dimension's bin cross-entropy at `position`: the recorded bin alone
// when sigma is 0, else every bin within four sigmas with the mass a Gaussian of sd sigma bins
// around the recorded value puts on its interval (a bin of index i covers [i b, (i + 1) b) on the
// positive side and (-(i + 1) b, -i b] on the negative one: bin_of's floor), normalised to 1.
std::vector<LossTarget> action_bin_targets(const ModelBundle& m, const ActionBin& recorded, double value, int position, float sigma) {
  const auto& bins = m.vocab.actions();
  const int dim = recorded.dim;
  if (sigma <= 0) return {{position, m.vocab.action_token(recorded), 1.0f}};
  const double b = bins.config().bin_size, sd = sigma * b;
  const double v = std::clamp(value, -bins.config().dims.at(dim).range, bins.config().dims.at(dim).range);
  const auto cdf = [&](double x) { return 0.5 * std::erfc(-(x - v) / (sd * std::sqrt(2.0))); };
  const int reach = static_cast<int>(std::ceil(4.0 * sigma)) + 1;
  std::vector<LossTarget> targets;
  double total = 0;
  for (int side = 0; side < 2; ++side) {
    const bool negative = side == 1;
    const int centre = static_cast<int>(std::floor(std::abs(v) / b)) * ((v < 0) == negative ? 1 : -1);  // may be past 0 on this side
    for (int i = std::max(0, centre - reach); i <= std::min(bins.bins_per_sign(dim) - 1, centre + reach); ++i) {
      const double lo = negative ? -(i + 1) * b : i * b, hi = negative ? -i * b : (i + 1) * b;
      const double mass = cdf(hi) - cdf(lo);
      if (mass < 1e-6) continue;
      targets.push_back({position, m.vocab.action_token({dim, negative, i}), static_cast<float>(mass)});
      total += mass;
    }
  }
  for (auto& t : targets) t.weight = static_cast<float>(t.weight / total);
  return targets;
}

}  // namespace

TrainingSequence planner_sequence(const ModelBundle& m, CodeCache& codes, const dataset::PlannerSample& s, const LossWeights& w,
                                  bool direct_policy, const CurrentOverride& current) {
  PromptInputs in = prompt_inputs(codes, *s.episode, s.start, s.goal, direct_policy ? s.start : s.current);
  if (!current.codes.empty()) in.current = current.codes;
  if (current.pose) in.current_pose = current.pose;
  TrainingSequence seq;
  seq.tokens = action_prompt(m.vocab, m.text, m.prompt_template, in).tokens;
  if (m.prompt_template == PromptTemplate::Official) {  // "Stop" or "Move by dx: <..>, dy: <..>, dyaw: <..>"
    const auto bins = m.vocab.actions().encode(std::vector<double>(s.action.data(), s.action.data() + s.action.size()));
    append_official_label(seq, m, s.stop ? official::kStopText : m.vocab.actions().action_text(bins), w.plan, w);
    return seq;
  }
  const int first = static_cast<int>(seq.tokens.size()) - 1;  // logits here predict the first target
  if (w.stop_vs_move > 0)
    seq.loss.decisions.push_back({Segment{m.vocab.stop(), 1}, m.vocab.action_dim(0), {{first, s.stop, 1.0f}}, w.plan * w.stop_vs_move});
  if (s.stop) {
    seq.tokens.push_back(m.vocab.stop());
    seq.loss.cross_entropy.push_back({{{first, m.vocab.stop(), 1.0f}}, w.plan, w.label_smoothing});
    return seq;
  }
  const auto bins = m.vocab.actions().encode(std::vector<double>(s.action.data(), s.action.data() + s.action.size()));
  const int dims = static_cast<int>(bins.size());
  for (int d = 0; d < dims; ++d) {
    seq.tokens.push_back(m.vocab.action_token(bins[d]));
    seq.loss.restricted.push_back({m.vocab.action_dim(d), action_bin_targets(m, bins[d], s.action[d], first + d, w.action_bin_sigma), w.plan / dims,
                                   w.label_smoothing});
  }
  add_sign_decision(seq, m, first, dims - 1, s.action[dims - 1], w.turn_threshold, w.plan * w.turn_sign);
  if (dims > 2) add_sign_decision(seq, m, first, 1, s.action[1], w.lateral_threshold, w.plan * w.lateral_sign);
  // The restricted softmax alone never weighs the first bin against Stop, so a model trained
  // on it alone learns "Stop" wins at the first action position. A full-vocabulary term on the
  // first token (what the published code used at every action position) teaches that decision.
  if (w.stop_decision > 0)
    seq.loss.cross_entropy.push_back({{{first, m.vocab.action_token(bins[0]), 1.0f}}, w.plan * w.stop_decision, w.label_smoothing});
  return seq;
}

TrainingSequence world_sequence(const ModelBundle& m, CodeCache& codes, const dataset::WorldModelSample& s,
                                const RowMatrix& distance, const LossWeights& w, const CurrentOverride& current) {
  PromptInputs in = prompt_inputs(codes, *s.episode, s.start, s.goal, s.current);
  if (!current.codes.empty()) in.current = current.codes;
  if (current.pose) in.current_pose = current.pose;
  in = world_model_inputs(in, m.world_anchor);  // the same inputs as the rollout's image substep
  const auto bins = m.vocab.actions().encode(std::vector<double>(s.action.data(), s.action.data() + s.action.size()));
  TrainingSequence seq;
  seq.planner = false;
  seq.tokens = visualization_prompt(m.vocab, m.text, m.prompt_template, in, bins).tokens;
  append_image_target(seq, m, codes.codes(s.episode->frames.at(s.next)), distance, w, in.current);
  if (m.prompt_template == PromptTemplate::Official) {  // the label "<image>" closes the turn
    seq.loss.cross_entropy.push_back({{{static_cast<int>(seq.tokens.size()) - 1, m.vocab.end_of_turn(), 1.0f}}, w.world, w.label_smoothing});
    seq.tokens.push_back(m.vocab.end_of_turn());
  }
  return seq;
}

void append_image_target(TrainingSequence& seq, const ModelBundle& m, std::span<const int> codes, const RowMatrix& distance,
                         const LossWeights& w, std::span<const int> current) {
  seq.tokens.push_back(m.vocab.begin_image());
  CodebookDistanceTerm term{m.vocab.image(), &distance, {}, w.world};
  for (std::size_t i = 0; i < codes.size(); ++i) {
    const bool changed = i < current.size() && current[i] != codes[i];
    term.targets.push_back({static_cast<int>(seq.tokens.size()) - 1, m.vocab.image_token(codes[i]), changed ? w.changed_code_weight : 1.0f});
    seq.tokens.push_back(m.vocab.image_token(codes[i]));
  }
  seq.tokens.push_back(m.vocab.end_image());
  if (w.image_code_ce > 0)
    seq.loss.restricted.push_back({m.vocab.image(), term.targets, w.image_code_ce, w.label_smoothing});
  seq.loss.codebook.push_back(std::move(term));
}

}  // namespace uniwm::planner
