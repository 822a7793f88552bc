#include "planner/stop_probe.h"

#include <cmath>

#include "planner/action_prompt.h"
#include "planner/sim_views.h"
#include "planner/training_sequences.h"
#include "worldmodel/error.h"
#include "worldmodel/generation.h"
#include "worldmodel/transformer.h"

namespace uniwm::planner {

using namespace worldmodel;

nlohmann::json StopProbe::to_json() const {
  return {{"tasks", tasks}, {"p_stop_at_goal", at_goal}, {"p_stop_one_step_before", before_goal}, {"p_stop_mid_path", mid_path},
          {"p_stop_near_goal", near_goal}, {"near_goal_views", near_goal_views}};
}

StopProbe probe_stop(const ModelBundle& m, const ProbeConfig& c) {
  const std::vector<dataset::Episode> eps = probe_tasks(c, "stop probe");
  SimViews views(c.data);
  CodeCache codes(*m.images);
  const Transformer tf(*m.model);
  auto p_stop = [&](const dataset::Episode& e, std::span<const int> current) {
    PromptInputs in = prompt_inputs(codes, e, 0, e.steps(), 0);
    in.current = current;
    const Prompt p = action_prompt(m.vocab, m.text, m.prompt_template, in);
    KvCache cache(tf.config(), static_cast<int>(p.tokens.size()));
    const RowMatrix logits = tf.forward(p.tokens, cache, nullptr, true);
    return ActionConstraint(m.vocab).stop_share({logits.data() + (logits.rows() - 1) * logits.cols(), static_cast<std::size_t>(logits.cols())});
  };
  StopProbe r;
  for (const auto& e : eps) {
    const int T = e.steps();
    r.at_goal += p_stop(e, codes.codes(e.frames[static_cast<std::size_t>(T)]));
    r.before_goal += p_stop(e, codes.codes(e.frames[static_cast<std::size_t>(T - 1)]));
    r.mid_path += p_stop(e, codes.codes(e.frames[static_cast<std::size_t>(T / 2)]));
    if (views.covers(e)) {
      const auto& g = e.poses[static_cast<std::size_t>(T)];
      const sim::CameraPose at{g.x * e.step_length, g.y * e.step_length, g.yaw};
      const sim::CameraPose off{at.x + 0.15 * std::cos(g.yaw + 1.0), at.y + 0.15 * std::sin(g.yaw + 1.0), g.yaw + 0.1};
      if (const auto view = views.render(e, at, off)) {
        r.near_goal += p_stop(e, m.images->encode(*view));
        ++r.near_goal_views;
      }
    }
    ++r.tasks;
  }
  r.at_goal /= r.tasks;
  r.before_goal /= r.tasks;
  r.mid_path /= r.tasks;
  if (r.near_goal_views > 0) r.near_goal /= r.near_goal_views;
  return r;
}

}  // namespace uniwm::planner
