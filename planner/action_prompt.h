#pragma once
// The planner role's prompt: task text, Start, Goal, Current observations, the start pose as
// text, the end-of-turn separator; the target that follows is one bin token per action
// dimension (or Stop).
#include "worldmodel/prompt.h"

namespace uniwm::planner {

worldmodel::Prompt action_prompt(const worldmodel::Vocabulary& vocab, const worldmodel::BpeTokenizer& text,
                                 worldmodel::PromptTemplate t, const worldmodel::PromptInputs& in);

}  // namespace uniwm::planner
