#include "worldmodel/codebook_embeddings.h"

#include <cmath>
#include <random>
#include <string>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

void init_image_rows_from_codebook(Model& model, const Vocabulary& vocab, const Codebook& codebook, std::uint64_t seed, float std) {
  const Segment image = vocab.image();
  if (codebook.rows() != image.size)
    throw Error("image embeddings from the codebook: the codebook has " + std::to_string(codebook.rows()) + " codes, the vocabulary " +
                std::to_string(image.size) + " image tokens");
  if (codebook.rows() < 2) throw Error("image embeddings from the codebook: a codebook of " + std::to_string(codebook.rows()) + " code");
  const int hidden = model.config().hidden_size;
  const Eigen::RowVectorXf mean = codebook.colwise().mean();
  const Codebook centred = codebook.rowwise() - mean;
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  Eigen::MatrixXf projection(codebook.cols(), hidden);
  for (Eigen::Index i = 0; i < projection.size(); ++i) projection.data()[i] = normal(rng);
  Codebook rows = centred * projection;
  const double rms = std::sqrt(rows.squaredNorm() / static_cast<double>(rows.size()));
  if (!(rms > 0)) throw Error("image embeddings from the codebook: every code is the same patch");
  rows *= static_cast<float>(std / rms);
  for (const char* name : {"model.embed_tokens.weight", "lm_head.weight"}) {
    std::span<float> t = model.weights().tensor(name);
    for (int k = 0; k < image.size; ++k)
      for (int h = 0; h < hidden; ++h) t[static_cast<std::size_t>(image.offset + k) * hidden + h] = rows(k, h);
  }
}

}  // namespace uniwm::worldmodel
