#pragma once
// Image-code embeddings trained as a free row per code plus one linear map of the code's patch
// pixels shared by every code: E[code] = E0[code] + P x[code], x the code's centred, scaled
// codebook vector. Ids alone tell the backbone nothing of what a code looks like, so each of
// the 1024 rows learns from its own occurrences only; through P, codes that look alike move
// alike (docs/RESULTS.md, session 24: a reader of code ids regresses the move better with the
// map than without; a 3,000-step fine-tune of the default with it did not). Only the optimisation changes: the saved model holds E itself, P folded
// in, so inference and the architecture are unchanged; P is kept beside the checkpoint to resume.
#include <filesystem>
#include <optional>

#include "worldmodel/image_tokenizer.h"
#include "worldmodel/optimizer.h"
#include "worldmodel/parameters.h"
#include "worldmodel/vocabulary.h"

namespace uniwm::planner {

class ImagePixelMap {
 public:
  // The map starts at zero, so a fine-tune starts from the model exactly as it is.
  ImagePixelMap(const worldmodel::Codebook& codebook, worldmodel::Segment image_ids, int hidden, const worldmodel::AdamWConfig& optimizer);

  // After the model's optimizer has stepped on `grads` (the step's averaged gradients, whose
  // image rows of embed_tokens are E0's gradient): P's gradient, P's own step, and P's change
  // added to the image rows of `weights`.
  void step(const worldmodel::ParameterSet& grads, worldmodel::ParameterSet& weights);

  void save(const std::filesystem::path& dir) const;  // the map and its optimizer state
  void load(const std::filesystem::path& dir);        // throws naming the file when absent

  const worldmodel::ParameterSet& map() const { return map_; }
  static constexpr const char* kFile = "image_pixel_map.safetensors";
  static constexpr const char* kOptimizerFile = "optimizer_image_pixel_map.safetensors";

 private:
  worldmodel::RowMatrix pixels_;  // [codes, patch values]
  worldmodel::Segment ids_;
  worldmodel::ParameterSet map_, grads_;
  std::optional<worldmodel::AdamW> optimizer_;
};

}  // namespace uniwm::planner
