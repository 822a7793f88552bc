#include "planner/stop_probe.h"

#include "planner/action_prompt.h"
#include "planner/goal_views.h"
#include "planner/training_sequences.h"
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
  SimViews sim(c.data);
  CodeCache codes(*m.images);
  const Transformer tf(*m.model);
  auto p_stop = [&](const dataset::Episode& e, const cv::Mat& current_view) {
    const std::vector<int> current = m.images->encode(current_view);
    PromptInputs in = prompt_inputs(codes, e, 0, e.steps(), 0);
    in.current = current;
    const Prompt p = action_prompt(m.vocab, m.text, m.prompt_template, in);
    KvCache cache(tf.config(), static_cast<int>(p.tokens.size()));
    const RowMatrix logits = tf.forward(p.tokens, cache, nullptr, true);
    return ActionConstraint(m.vocab).stop_share({logits.data() + (logits.rows() - 1) * logits.cols(), static_cast<std::size_t>(logits.cols())});
  };
  StopProbe r;
  for (const auto& e : eps) {
    const GoalViews v = goal_views(sim, e);
    r.at_goal += p_stop(e, v.goal);
    r.before_goal += p_stop(e, v.before);
    r.mid_path += p_stop(e, v.mid);
    if (v.near) {
      r.near_goal += p_stop(e, *v.near);
      ++r.near_goal_views;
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
