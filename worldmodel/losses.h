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

// A two-way decision between two disjoint id groups at a position: -log of the chosen
// group's share of their joint probability mass. That is the decision the grouped decoder
// makes between Stop (one id) and moving (all of the first dimension's bins), learnt without
// the bin-identity entropy a full cross-entropy on the first token carries.
struct GroupDecisionTerm {
  Segment first, second;  // disjoint
  struct Target {
    int position = 0;
    bool first = true;  // the target is the first group
    float weight = 1.0f;
  };
  std::vector<Target> targets;
  float scale = 1.0f;
};

struct LossSpec {
  std::vector<CrossEntropyTerm> cross_entropy;
  std::vector<RestrictedCrossEntropyTerm> restricted;
  std::vector<CodebookDistanceTerm> codebook;
  std::vector<GroupDecisionTerm> decisions;
};

struct LossValues {
  double total = 0.0;
  std::vector<double> cross_entropy, restricted, codebook, decisions;  // each term's weighted mean
};

// Each term is the weighted mean over its targets, times its scale; total is their sum.
// dlogits (same shape as logits) receives the gradient when given.
LossValues compute_losses(const RowMatrix& logits, const LossSpec& spec, RowMatrix* dlogits);

// Distance matrix between codebook rows: Euclidean, or squared when `squared`.
RowMatrix codebook_distances(const RowMatrix& codebook, bool squared);

}  // namespace uniwm::worldmodel
