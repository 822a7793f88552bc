#pragma once
// Image-code embeddings that start from what the codes look like: a fixed random projection of
// each code's patch pixels (Johnson-Lindenstrauss: distances between patches are kept up to a
// small distortion), so codes of similar patches start with similar rows in embed_tokens and
// lm_head. A backbone that learns its image ids from scratch starts with 1,024 unrelated rows and
// must learn from the navigation data alone that two codes differ by a shift of a few pixels.
#include <cstdint>

#include "worldmodel/image_tokenizer.h"
#include "worldmodel/model.h"
#include "worldmodel/vocabulary.h"

namespace uniwm::worldmodel {

// Overwrites the image-code rows of model.embed_tokens.weight and lm_head.weight with the
// projection of the centred codebook, scaled to the RMS `std` (what Model::random gives every
// other row). Throws when the codebook's size is not the vocabulary's image segment.
void init_image_rows_from_codebook(Model& model, const Vocabulary& vocab, const Codebook& codebook, std::uint64_t seed,
                                   float std = 0.02f);

}  // namespace uniwm::worldmodel
