#pragma once
// How often two sets of logits [positions, vocab] pick the same top-1 token: the accuracy measure
// of a lower-precision model against its F32 reference (quantize tests, bench/dtype_accuracy).
#include "worldmodel/parameters.h"

namespace uniwm::worldmodel {

inline int top1_matches(const RowMatrix& reference, const RowMatrix& other) {
  int same = 0;
  for (Eigen::Index t = 0; t < reference.rows(); ++t) {
    Eigen::Index a = 0, b = 0;
    reference.row(t).maxCoeff(&a);
    other.row(t).maxCoeff(&b);
    same += a == b;
  }
  return same;
}

inline double top1_agreement(const RowMatrix& reference, const RowMatrix& other) {
  return static_cast<double>(top1_matches(reference, other)) / static_cast<double>(reference.rows());
}

}  // namespace uniwm::worldmodel
