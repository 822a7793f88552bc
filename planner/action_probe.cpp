#include "planner/action_probe.h"

#include <algorithm>
#include <cmath>

#include "planner/action_prompt.h"
#include "planner/local_components.h"
#include "planner/training_sequences.h"

namespace uniwm::planner {

using namespace worldmodel;

namespace {
nlohmann::json vec(const Eigen::Vector3d& v) { return {v[0], v[1], v[2]}; }

// Mass of one action dimension's predicted distribution above +margin and below -margin, with
// the recorded values of the dimensions before it fed as the first action tokens.
std::pair<double, double> side_masses(const Transformer& transformer, const Vocabulary& vocab, std::vector<int> tokens,
                                      const Eigen::Vector3d& recorded, int dim, double margin) {
  const ActionBinTokenizer& bins = vocab.actions();
  for (int d = 0; d < dim; ++d) tokens.push_back(vocab.action_token(bins.bin_of(d, recorded[d])));
  KvCache cache(transformer.config(), static_cast<int>(tokens.size()));
  const RowMatrix logits = transformer.forward(tokens, cache, nullptr, true);
  const Segment segment = vocab.action_dim(dim);
  const auto row = logits.row(logits.rows() - 1);
  double top = -1e300;
  for (int id = segment.offset; id < segment.offset + segment.size; ++id) top = std::max(top, static_cast<double>(row[id]));
  double total = 0, pos = 0, neg = 0;
  for (int id = segment.offset; id < segment.offset + segment.size; ++id) {
    const double p = std::exp(row[id] - top);
    const double v = bins.value_of(vocab.action_bin(id));
    total += p;
    if (v > margin) pos += p;
    if (v < -margin) neg += p;
  }
  return {pos / total, neg / total};
}

// Adds one turning step's masses to a side-mass tally: `sign` is the recorded side.
void tally(SideMass& m, std::pair<double, double> masses, double sign) {
  const double same = sign > 0 ? masses.first : masses.second, other = sign > 0 ? masses.second : masses.first;
  ++m.steps;
  m.same += same;
  m.other += other;
  if (same > other) ++m.agrees;
}

nlohmann::json side_json(const SideMass& m) {
  return {{"agreement", m.steps > 0 ? static_cast<double>(m.agrees) / m.steps : 0.0},
          {"recorded_side_mass", m.steps > 0 ? m.same / m.steps : 0.0},
          {"other_side_mass", m.steps > 0 ? m.other / m.steps : 0.0},
          {"steps", m.steps},
          {"margin", m.margin}};
}
}  // namespace

nlohmann::json ActionProbe::to_json() const {
  const int moves = steps - false_stops;
  const nlohmann::json yaw = side_json(yaw_mass);
  return {{"tasks", tasks},
          {"steps", steps},
          {"false_stops", false_stops},
          {"moves", moves},
          {"mean_abs_error", vec(error)},
          {"straight_ahead_error", vec(straight_error)},
          {"median_action_error", vec(median_error)},
          {"turn_steps", turn_steps},
          {"turn_sign_agreement", turn_steps > 0 ? static_cast<double>(turn_sign_agrees) / turn_steps : 0.0},
          {"turn_threshold", turn_threshold},
          {"wrong_way_turns", turn_steps > 0 ? static_cast<double>(wrong_way_turns) / turn_steps : 0.0},
          {"straight_steps", straight_steps},
          {"straight_threshold", straight_threshold},
          {"false_turns", straight_steps > 0 ? static_cast<double>(false_turns) / straight_steps : 0.0},
          {"turn_mass_agreement", yaw["agreement"]},
          {"turn_side_mass", yaw["recorded_side_mass"]},
          {"other_side_mass", yaw["other_side_mass"]},
          {"turn_mass_steps", yaw_mass.steps},
          {"turn_mass_margin", yaw_mass.margin},
          {"lateral_mass", side_json(lateral_mass)},
          {"units", "dx, dy in steps of the dataset's step length; dyaw in radians"}};
}

ActionProbe probe_actions(const ModelBundle& m, const ProbeConfig& c, bool direct_policy) {
  const std::vector<dataset::Episode> eps = probe_tasks(c, "action probe");
  CodeCache codes(*m.images);
  LocalBackbone backbone(m);
  const Transformer transformer(*m.model);
  std::vector<Eigen::Vector3d> truth, predicted;
  ActionProbe r;
  for (const auto& e : eps) {
    for (int t = 0; t < e.steps(); ++t) {
      const PromptInputs in = prompt_inputs(codes, e, 0, e.steps(), direct_policy ? 0 : t);
      const Prompt p = action_prompt(m.vocab, m.text, m.prompt_template, in);
      const std::vector<int> act = backbone.generate(p.tokens, Role::Action, m.decoding, nullptr);
      ++r.steps;
      const Eigen::Vector3d& recorded = e.actions[static_cast<std::size_t>(t)];
      if (std::abs(recorded[2]) > r.turn_threshold) {
        tally(r.yaw_mass, side_masses(transformer, m.vocab, p.tokens, recorded, 2, r.yaw_mass.margin), recorded[2]);
        if (std::abs(recorded[1]) > r.lateral_mass.margin)
          tally(r.lateral_mass, side_masses(transformer, m.vocab, p.tokens, recorded, 1, r.lateral_mass.margin), recorded[1]);
      }
      if (act.empty() || act[0] == m.vocab.stop()) {
        ++r.false_stops;
        continue;
      }
      std::vector<ActionBin> bins;
      for (int id : act) bins.push_back(m.vocab.action_bin(id));
      const auto v = m.vocab.actions().decode(bins);
      predicted.emplace_back(v.at(0), v.size() > 1 ? v[1] : 0.0, v.size() > 2 ? v[2] : 0.0);
      truth.push_back(e.actions[static_cast<std::size_t>(t)]);
    }
    ++r.tasks;
  }
  Eigen::Vector3d median;
  for (int d = 0; d < 3; ++d) {
    std::vector<double> column;
    for (const auto& a : truth) column.push_back(a[d]);
    if (column.empty()) break;
    std::nth_element(column.begin(), column.begin() + static_cast<long>(column.size() / 2), column.end());
    median[d] = column[column.size() / 2];
  }
  for (std::size_t i = 0; i < truth.size(); ++i) {
    r.error += (predicted[i] - truth[i]).cwiseAbs();
    r.straight_error += (Eigen::Vector3d(1, 0, 0) - truth[i]).cwiseAbs();
    r.median_error += (median - truth[i]).cwiseAbs();
    if (std::abs(truth[i][2]) > r.turn_threshold) {
      ++r.turn_steps;
      if (predicted[i][2] * truth[i][2] > 0) ++r.turn_sign_agrees;
      if (predicted[i][2] * truth[i][2] < 0 && std::abs(predicted[i][2]) > r.turn_threshold) ++r.wrong_way_turns;
    } else if (std::abs(truth[i][2]) < r.straight_threshold) {
      ++r.straight_steps;
      if (std::abs(predicted[i][2]) > r.turn_threshold) ++r.false_turns;
    }
  }
  if (!truth.empty()) {
    const double n = static_cast<double>(truth.size());
    r.error /= n;
    r.straight_error /= n;
    r.median_error /= n;
  }
  return r;
}

}  // namespace uniwm::planner
