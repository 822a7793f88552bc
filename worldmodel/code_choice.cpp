#include "worldmodel/code_choice.h"

#include <Eigen/Core>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

CodeChoice code_choice_from(const std::string& name, const std::string& where) {
  if (name == "mode") return CodeChoice::Mode;
  if (name == "nearest_mean") return CodeChoice::NearestMean;
  throw Error(where + ": image code choice '" + name + "' is not 'mode' or 'nearest_mean'");
}

std::string to_string(CodeChoice choice) { return choice == CodeChoice::NearestMean ? "nearest_mean" : "mode"; }

int nearest_expected_code(std::span<const float> code_logits, const Codebook& codebook) {
  const auto n = static_cast<Eigen::Index>(code_logits.size());
  if (n == 0 || n != codebook.rows())
    throw Error("image code choice: " + std::to_string(n) + " code logits for a codebook of " + std::to_string(codebook.rows()) + " codes");
  const Eigen::Map<const Eigen::VectorXf> logits(code_logits.data(), n);
  const Eigen::VectorXf p = (logits.array() - logits.maxCoeff()).exp().matrix();
  const Eigen::RowVectorXf mean = p.transpose() * codebook / p.sum();
  Eigen::Index best = 0;
  (codebook.rowwise() - mean).rowwise().squaredNorm().minCoeff(&best);
  return static_cast<int>(best);
}

}  // namespace uniwm::worldmodel
