#pragma once
// Writes a Hugging Face Chameleon/Anole model folder with seeded random weights in exactly the
// layout of leloy/Anole-7b-v0.1-hf: config.json (language-model fields, vq_config,
// vocabulary_map), preprocessor_config.json, tokenizer.json (byte-level BPE with Chameleon's
// Split pre-tokenizer), safetensors shards with model.safetensors.index.json, language model
// and VQGAN (model.vqmodel.*) weights. For tests, and for users to try the pipeline without
// downloading 14 GB. Tensors are generated and written one shard at a time, so a 7B-shaped
// folder needs about one shard of memory, not the model's.
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json_fwd.hpp>

#include "worldmodel/dtype.h"

namespace uniwm::worldmodel {

struct AnoleLayoutOptions {
  DType dtype = DType::BF16;
  std::size_t shard_bytes = std::size_t{5} << 30;  // Anole's shards are about 5 GB
  std::uint64_t seed = 0;
  int image_size = 512;  // preprocessor_config.json's size and crop
  // An official UniWM model's folder: the 1554 bin tokens added to tokenizer.json after the
  // base vocabulary and the embedding and lm_head resized to hold them (vocab_size grows).
  bool bin_tokens = false;
  // A random model whose visualisation substep opens its image at once, as a trained UniWM
  // does (a random one almost never samples <racm3:break> among its first 19 tokens, so the
  // official generation would find no view): see ImageOpeningShift.
  bool opens_images = false;
};

// What opens_images adds to random weights: every embedding row is shifted by s along
// u = (1, ..., 1) / sqrt(hidden), with s = 8 sqrt(2 layers + 1), eight times the spread the
// random layers add along u, so the last hidden state keeps the shift; and lm_head's row of
// <racm3:break> is 20 u, so that <boi> outweighs every other logit wherever it is allowed.
struct ImageOpeningShift {
  static double embedding_shift(int layers) { return 8.0 * std::sqrt(2.0 * layers + 1.0); }
  static constexpr double kBoiWeight = 20.0;
};

// Vocabulary layout (as Anole's): <s> 0, <pad> 1, </s> 2, <unk> 3, the K image codes at 4..K+3,
// <eoss> K+4, <racm3:break> K+5, reserved tokens, <reserved08706> at K+518 and <image> at K+519,
// then the BPE text tokens, then reserved tokens up to vocab_size.
// config: a Hugging Face style config.json object (language-model fields; vq_config optional,
// Chameleon's when absent). Throws naming the field when vocab_size cannot hold the layout.
void write_anole_folder(const std::filesystem::path& dir, const nlohmann::json& config, const AnoleLayoutOptions& options);

}  // namespace uniwm::worldmodel
