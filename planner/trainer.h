#pragma once
// `uniwm train`: interleaved planner and world-model samples in every batch, L_plan + L_world,
// full or LoRA training, warmup + cosine AdamW, periodic checkpoints and resume, deterministic
// for a seed and thread count.
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "planner/augmentation.h"
#include "planner/step_strategy.h"
#include "planner/training_sequences.h"
#include "worldmodel/lora.h"
#include "worldmodel/model_config.h"
#include "worldmodel/optimizer.h"
#include "worldmodel/patch_vq_tokenizer.h"
#include "worldmodel/weight_matrix.h"

namespace uniwm::planner {

struct TrainConfig {
  std::vector<std::string> data;         // dataset folders
  double test_fraction = 0.1;            // held out by a seeded hash of the trajectory name
  std::uint64_t split_seed = 0;
  std::string image_tokenizer;           // an existing tokenizer, or empty to learn one on the training frames
  worldmodel::PatchVqConfig tokenizer;   // used when learning one
  nlohmann::json model;                  // Hugging Face config fields; vocab_size is filled in
  std::string prompt_template = "compact";
  int text_vocab = 320;
  int steps = 1000;
  int batch = 8;                         // sequences per optimizer step
  // Share of each batch's draws that are planner samples when both roles train; the others are
  // world-model samples, spread evenly through the batch. 0.5: the two in turn, as every model
  // before session 24.
  double planner_share = 0.5;
  worldmodel::AdamWConfig optimizer;
  LossWeights loss;
  Augmentation augment;                  // goal relabelling and current-observation noise (off by default)
  std::string distance = "euclidean";    // or "squared" (the paper's Eq. 6)
  bool planner_only = false;             // the direct-policy baseline: no imagination
  // Which samples train this model: "both" (UniWM, interleaved), or one role alone for the
  // separate planner + world-model pair ("planner": planner samples with the real current
  // observation; "world": world-model samples only).
  std::string roles = "both";
  // interleave (UniWM: planner and world-model samples in turn) or predict_both (every sample
  // is a planner sample whose move is followed by the next observation's image tokens).
  StepStrategy step_strategy = StepStrategy::Interleave;
  // Which view the world-model samples imagine from (step_strategy.h): current_view (the paper),
  // or start_view, which needs prompt_template compact_pose and interleave. Saved with the model.
  WorldAnchor world_anchor = WorldAnchor::CurrentView;
  // With interleave: each planner sample's move is also followed by the view it leads to, as in
  // predict both, while the world-model samples stay (a Stop, and a sample whose current view is
  // imagined, carry none). The rollout is unchanged.
  bool planner_outcome = false;
  // With planner_outcome: whether the move onto the task's goal carries its outcome too, which is
  // the goal's own view, already in the prompt. The Stop contrast makes that move a quarter of the
  // planner draws, and so many targets that copy the prompt's goal view teach the world model to
  // imagine the goal's view early, after which the planner rightly stops (docs/RESULTS.md,
  // session 31). false: those moves carry none; the world-model samples still show the last step.
  bool planner_outcome_at_goal = true;
  // Whether the world-model samples of the step onto the goal train, whose target is the goal's
  // view, already in the prompt: one target in ten that a copy of the prompt gets right. false:
  // they are left out, so that no target of the world model can be read off the prompt.
  bool world_target_at_goal = true;
  std::optional<worldmodel::LoraConfig> lora;
  std::string init_from;                 // a model folder to start from (LoRA or fine-tuning)
  // How a new model's image-code rows of embed_tokens and lm_head start: "random" (like every
  // other row), or "codebook": a fixed random projection of each code's patch pixels, so that
  // codes that look alike start alike (the backbone learns ids otherwise, none related).
  std::string image_embeddings = "random";
  // > 0: the image-code rows of embed_tokens train as a free row plus a linear map of the code's
  // patch pixels shared by all codes (planner/image_pixel_map.h), the map under its own AdamW of
  // this peak learning rate (the optimizer's other settings). 0: off, as every model before.
  double image_pixel_map_lr = 0.0;
  std::uint64_t seed = 0;
  int threads = 2;
  // What the products compute in: f32 (the reference) or bf16 (mixed precision: BF16 products
  // with F32 accumulation; master weights, gradients and the optimizer's state stay F32).
  worldmodel::MatmulPrecision compute = worldmodel::MatmulPrecision::F32;
  std::string out;
  int checkpoint_every = 200;
  memory::MemoryConfig memory;

  static TrainConfig from_json(const nlohmann::json& j, const std::string& where);
  // The config in a JSON file; errors name the file and the field.
  static TrainConfig read(const std::filesystem::path& path);
  nlohmann::json to_json() const;
  // A new model's architecture: 'model' completed with the vocabulary's size (known only once
  // the tokenizers are learnt) and the default context; errors name the missing field.
  worldmodel::ModelConfig new_model_config(int vocab_size) const;
};

// Whether draw b of a batch is a world-model sample when both roles train: the world-model
// share 1 - planner_share, spread evenly (the draws where floor((b + 1)(1 - share)) steps up),
// so 0.5 gives the two in turn.
bool is_world_draw(double planner_share, int b);

struct TrainProgress {
  int step = 0, steps = 0;
  double plan_loss = 0, world_loss = 0, tokens_per_second = 0, eta_seconds = 0;
};

// Runs (or resumes) training; writes the model folder to config.out. Returns the final losses.
TrainProgress train(const TrainConfig& config, const std::function<void(const TrainProgress&)>& progress = {});

// The episodes of the configured data folders on one side of the split.
std::vector<dataset::Episode> split_episodes(const std::vector<std::string>& data, double test_fraction,
                                             std::uint64_t seed, bool test);

}  // namespace uniwm::planner
