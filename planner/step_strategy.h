#pragma once
// How one navigation step is predicted (the paper's ablation 7, Table "step strategies").
// Interleave (UniWM): a planner substep decides the action, then a separate world-model substep,
// prompted with that action, imagines the next observation. Predict both: one sequence outputs
// the action and, right after it, the next observation's image tokens; trained on samples that
// carry both targets.
#include <string>

#include "worldmodel/prompt.h"

namespace uniwm::planner {

enum class StepStrategy { Interleave, PredictBoth };

// "interleave" | "predict_both"; anything else throws naming `where`.
StepStrategy step_strategy_from(const std::string& name, const std::string& where);
std::string to_string(StepStrategy strategy);

// Which view the world-model substep imagines from. CurrentView (the paper): the current
// observation, in open loop the view imagined the step before. StartView: the task's start view,
// with the compact_pose template's current pose saying where the robot now stands, so each
// imagined view is one prediction from a real view at the integrated pose rather than the last
// of a chain. A deviation from the paper: open loop, a view imagined from an imagined view cannot
// show a turn smaller than a code and so never accumulates one (docs/RESULTS.md, session 34).
enum class WorldAnchor { CurrentView, StartView };

// "current_view" | "start_view"; anything else throws naming `where`.
WorldAnchor world_anchor_from(const std::string& name, const std::string& where);
std::string to_string(WorldAnchor anchor);
// Throws, naming `where`, for start_view without compact_pose and interleave.
void check_world_anchor(WorldAnchor anchor, worldmodel::PromptTemplate t, StepStrategy strategy, const std::string& where);
// The world-model substep's inputs: `in`, with the start view as the current one when anchored there.
worldmodel::PromptInputs world_model_inputs(const worldmodel::PromptInputs& in, WorldAnchor anchor);

}  // namespace uniwm::planner
