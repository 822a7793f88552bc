#include "planner/step_strategy.h"

#include "worldmodel/error.h"

namespace uniwm::planner {

StepStrategy step_strategy_from(const std::string& name, const std::string& where) {
  if (name == "interleave") return StepStrategy::Interleave;
  if (name == "predict_both") return StepStrategy::PredictBoth;
  throw Error(where + " must be interleave or predict_both, not '" + name + "'");
}

std::string to_string(StepStrategy s) { return s == StepStrategy::PredictBoth ? "predict_both" : "interleave"; }

WorldAnchor world_anchor_from(const std::string& name, const std::string& where) {
  if (name == "current_view") return WorldAnchor::CurrentView;
  if (name == "start_view") return WorldAnchor::StartView;
  throw Error(where + " must be current_view or start_view, not '" + name + "'");
}

std::string to_string(WorldAnchor a) { return a == WorldAnchor::StartView ? "start_view" : "current_view"; }

void check_world_anchor(WorldAnchor anchor, worldmodel::PromptTemplate t, StepStrategy strategy, const std::string& where) {
  if (anchor == WorldAnchor::StartView && (t != worldmodel::PromptTemplate::CompactPose || strategy != StepStrategy::Interleave))
    throw Error(where + ": field 'world_anchor' start_view imagines from the start view at the current pose, which needs 'prompt_template' "
                "compact_pose and 'step_strategy' interleave (got " + worldmodel::to_string(t) + ", " + to_string(strategy) + ")");
}

worldmodel::PromptInputs world_model_inputs(const worldmodel::PromptInputs& in, WorldAnchor anchor) {
  worldmodel::PromptInputs out = in;
  if (anchor == WorldAnchor::StartView) out.current = in.start;
  return out;
}

}  // namespace uniwm::planner
