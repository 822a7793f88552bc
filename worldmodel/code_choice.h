#pragma once
// How greedy decoding picks an imagined view's code at each position.
//  Mode: the most likely code (the argmax every model so far decoded with).
//  NearestMean: the code nearest the expected codebook vector under the predicted
//  distribution. Since sum_k p_k |e_c - e_k|^2 = |e_c - mean|^2 + const, it is the code of
//  least expected squared codebook distance to the true one: the decision the world loss (the
//  expected codebook distance) trains for. Where several looks are likely, the mode commits to
//  one of them; this picks the code between them.
#include <span>
#include <string>

#include "worldmodel/image_tokenizer.h"

namespace uniwm::worldmodel {

enum class CodeChoice { Mode, NearestMean };
CodeChoice code_choice_from(const std::string& name, const std::string& where);  // "mode" | "nearest_mean"
std::string to_string(CodeChoice choice);

// code_logits: one logit per row of `codebook`, in code order. Returns the code whose row is
// nearest the softmax-weighted mean of the rows.
int nearest_expected_code(std::span<const float> code_logits, const Codebook& codebook);

}  // namespace uniwm::worldmodel
