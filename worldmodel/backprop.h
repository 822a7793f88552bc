#pragma once
// Training pass of the language model over one whole sequence: forward keeping the
// activations, the loss heads, and an explicit backward through every layer (llm.c style, no
// autograd). Gradients accumulate into the given buffers (same layouts as the parameters).
#include <span>

#include "worldmodel/lora.h"
#include "worldmodel/losses.h"
#include "worldmodel/model.h"

namespace uniwm::worldmodel {

struct Gradients {
  ParameterSet* model = nullptr;  // full training: every model tensor
  ParameterSet* lora = nullptr;   // LoRA training: the adapters only (the base stays frozen)
  // LoRA training that also trains lm_head whole (PEFT's modules_to_save): its gradient.
  MatrixMap* lm_head = nullptr;
};

class Transformer;

// Loss of the sequence under `spec`; backward runs when any gradient buffer is given. The
// forward is Transformer::forward_sequence (the one block forward of inference).
LossValues forward_backward(const Transformer& transformer, const LoraAdapters* lora, std::span<const int> tokens,
                            const LossSpec& spec, Gradients grads = {});
// The same, resolving the model's weights for this one call.
LossValues forward_backward(const Model& model, const LoraAdapters* lora, std::span<const int> tokens,
                            const LossSpec& spec, Gradients grads = {});

}  // namespace uniwm::worldmodel
