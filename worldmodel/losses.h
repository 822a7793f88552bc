#pragma once
// The loss heads the method needs, each returning its value and adding its gradient with
// respect to the logits: cross-entropy with per-position weights (optionally label smoothed),
// cross-entropy with the softmax restricted to a subset of ids (L_plan per action dimension),
// and the expected codebook distance over image-code logits (L_world, Eq. 6).
#include <vector>

#include "worldmodel/parameters.h"
#include "worldmodel/vocabulary.h"

namespace uniwm::worldmodel {

// logits row `position` predicts `target` with weight `weight`.
struct LossTarget {
  int position = 0;
  int target = 0;
  float weight = 1.0f;
};

struct CrossEntropyTerm {
  std::vector<LossTarget> targets;
  float scale = 1.0f;
  float label_smoothing = 0.0f;  // mass spread uniformly over the vocabulary (or the subset)
};

struct RestrictedCrossEntropyTerm {
  Segment ids;  // softmax over these ids only
  std::vector<LossTarget> targets;
  float scale = 1.0f;
  float label_smoothing = 0.0f;
};

struct CodebookDistanceTerm {
  Segment ids;                      // the image-code ids, in codebook order
  const RowMatrix* distance = nullptr;  // [K, K]: d(code_i, code_j)
  std::vector<LossTarget> targets;
  float scale = 1.0f;
};

struct LossSpec {
  std::vector<CrossEntropyTerm> cross_entropy;
  std::vector<RestrictedCrossEntropyTerm> restricted;
  std::vector<CodebookDistanceTerm> codebook;
};

struct LossValues {
  double total = 0.0;
  std::vector<double> cross_entropy, restricted, codebook;  // each term's weighted mean
};

// Each term is the weighted mean over its targets, times its scale; total is their sum.
// dlogits (same shape as logits) receives the gradient when given.
LossValues compute_losses(const RowMatrix& logits, const LossSpec& spec, RowMatrix* dlogits);

// Distance matrix between codebook rows: Euclidean, or squared when `squared`.
RowMatrix codebook_distances(const RowMatrix& codebook, bool squared);

}  // namespace uniwm::worldmodel
