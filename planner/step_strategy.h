#pragma once
// How one navigation step is predicted (the paper's ablation 7, Table "step strategies").
// Interleave (UniWM): a planner substep decides the action, then a separate world-model substep,
// prompted with that action, imagines the next observation. Predict both: one sequence outputs
// the action and, right after it, the next observation's image tokens; trained on samples that
// carry both targets.
#include <string>

namespace uniwm::planner {

enum class StepStrategy { Interleave, PredictBoth };

// "interleave" | "predict_both"; anything else throws naming `where`.
StepStrategy step_strategy_from(const std::string& name, const std::string& where);
std::string to_string(StepStrategy strategy);

}  // namespace uniwm::planner
