#pragma once
// A model config small enough for a test to build, run and save a model in milliseconds.
#include "worldmodel/model_config.h"

namespace uniwm::worldmodel::test_models {

inline ModelConfig small(int hidden = 32, int layers = 2) {
  ModelConfig c;
  c.vocab_size = 97;
  c.hidden_size = hidden;
  c.intermediate_size = 48;
  c.num_hidden_layers = layers;
  c.num_attention_heads = 4;
  c.num_key_value_heads = 2;
  c.max_position_embeddings = 64;
  return c;
}

}  // namespace uniwm::worldmodel::test_models
