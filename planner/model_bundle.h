#pragma once
// A UniWM checkpoint folder: the backbone (config.json, model.safetensors), the unified
// vocabulary, the text tokenizer (tokenizer.json), the image tokenizer, the prompt template
// and the memory settings, loaded and saved together and checked against each other.
#include <filesystem>
#include <memory>
#include <optional>

#include "memory/hierarchical_memory.h"
#include "planner/step_strategy.h"
#include "worldmodel/bpe_tokenizer.h"
#include "worldmodel/generation.h"
#include "worldmodel/image_tokenizer.h"
#include "worldmodel/lora.h"
#include "worldmodel/model.h"
#include "worldmodel/prompt.h"
#include "worldmodel/vocabulary.h"

namespace uniwm::planner {

// How a model folder is opened: a PEFT LoRA adapter to run on it (unmerged, or merged into
// owned weights).
struct ModelLoadOptions {
  std::filesystem::path adapter;  // empty: none
  bool merge = false;
  // Training an Anole folder that lacks rows for the bin tokens: resize the embedding and
  // lm_head to the tokenizer (new rows seeded, see grow_vocabulary in model_bundle.cpp).
  bool grow_vocabulary = false;
  std::uint64_t seed = 0;
  // What the mapped BF16 matrices compute in (prefill and training's forward): F32, the
  // reference, or oneDNN's BF16 matmul.
  worldmodel::MatmulPrecision matmul = worldmodel::MatmulPrecision::F32;
  // An Anole folder's weights copied into huge pages (WeightStorage::Resident) rather than
  // mapped from the page cache: a 7B model decodes about twice as fast; the copy is not shared.
  bool resident_weights = false;
};

// A Hugging Face Chameleon/Anole folder (config.json with vocabulary_map, tokenizer.json,
// safetensors shards) opens as an official UniWM model: weights mapped in their stored dtype,
// the VQGAN at 448 px behind the official 256 x 256 frames, the official bin tokens (added to
// the tokenizer as the official train.py does when tokenizer.json lacks them), the official
// prompt template, decoding and memory settings (MemoryConfig::published_code_for the model).
struct ModelBundle {
  worldmodel::Vocabulary vocab;
  worldmodel::BpeTokenizer text;
  std::shared_ptr<const worldmodel::ImageTokenizer> images;
  std::unique_ptr<worldmodel::Model> model;
  worldmodel::PromptTemplate prompt_template = worldmodel::PromptTemplate::Compact;
  memory::MemoryConfig memory;
  double step_length = 1.0;  // metres per normalised unit of the training data (informative)
  // uniwm.json decoding: stop_threshold (Stop when its probability against moving exceeds it;
  // 0.5, plain argmax, when absent) and bin_choice (how a bin is picked inside an action
  // dimension; "mode" when absent) and image_code_choice (how an imagined view's code is picked:
  // worldmodel/code_choice.h; "mode" when absent). Sampling stays greedy unless a run overrides it.
  worldmodel::DecodingSettings decoding;
  // step_strategy: how the model was trained to predict a step ("interleave" when absent).
  StepStrategy step_strategy = StepStrategy::Interleave;
  // world_anchor: which view the image substep imagines from ("current_view" when absent).
  WorldAnchor world_anchor = WorldAnchor::CurrentView;
  // The image substep's own decoding settings (the official model's); none: `decoding`.
  std::optional<worldmodel::DecodingSettings> image_decoding;
  // An adapter run unmerged on the (mapped) weights.
  std::optional<worldmodel::LoraAdapters> lora;

  static ModelBundle load(const std::filesystem::path& dir, const ModelLoadOptions& options = {});
  void save(const std::filesystem::path& dir) const;

 private:
  static ModelBundle load_folder(const std::filesystem::path& dir, const ModelLoadOptions& options);
};

}  // namespace uniwm::planner
