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

}  // namespace uniwm::planner
