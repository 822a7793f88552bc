#include "worldmodel/codebook_embeddings.h"

#include <gtest/gtest.h>

#include <cmath>

#include "../test_util.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

constexpr const char* kEmbed = "model.embed_tokens.weight";
constexpr const char* kHead = "lm_head.weight";

// Eight codes of 12 values: codes 0 and 1 nearly the same patch, code 2 far from both.
Codebook test_codebook() {
  Codebook c(8, 12);
  for (Eigen::Index k = 0; k < c.rows(); ++k)
    for (Eigen::Index i = 0; i < c.cols(); ++i) c(k, i) = static_cast<float>(std::sin(0.7 * (k + 1) * (i + 1)));
  c.row(1) = c.row(0).array() + 0.01f;
  c.row(2) = -c.row(0) * 3.0f;
  return c;
}

// A one-layer model over the vocabulary, small enough to check row by row.
ModelConfig one_layer(const Vocabulary& vocab, int hidden, int heads) {
  ModelConfig c;
  c.vocab_size = vocab.size();
  c.hidden_size = hidden;
  c.intermediate_size = hidden + hidden / 2;
  c.num_hidden_layers = 1;
  c.num_attention_heads = heads;
  c.num_key_value_heads = heads;
  c.max_position_embeddings = 16;
  return c;
}

Eigen::VectorXf row(const Model& m, const char* name, int r) {
  const auto t = m.weights().tensor(name);
  const int h = m.config().hidden_size;
  return Eigen::Map<const Eigen::VectorXf>(t.data() + static_cast<std::size_t>(r) * h, h);
}

TEST(CodebookEmbeddings, CodesThatLookAlikeStartAlikeAndNothingElseMoves) {
  const Vocabulary vocab = Vocabulary::compose(5, 8);
  const ModelConfig c = one_layer(vocab, 32, 4);
  Model m = Model::random(c, 3);
  const Model before = Model::random(c, 3);
  init_image_rows_from_codebook(m, vocab, test_codebook(), 11, 0.02f);
  const int first = vocab.image().offset;
  // Close patches, close rows; the far patch, a far row.
  EXPECT_LT((row(m, kEmbed, first) - row(m, kEmbed, first + 1)).norm(), 0.1 * (row(m, kEmbed, first) - row(m, kEmbed, first + 2)).norm());
  // The image rows' RMS is the std asked for; lm_head gets the same rows.
  double sq = 0;
  for (int k = 0; k < 8; ++k) {
    sq += row(m, kEmbed, first + k).squaredNorm();
    EXPECT_TRUE(row(m, kHead, first + k).isApprox(row(m, kEmbed, first + k)));
  }
  EXPECT_NEAR(std::sqrt(sq / (8.0 * c.hidden_size)), 0.02, 1e-4);
  // Every other row, and every other tensor, is untouched.
  for (int r = 0; r < vocab.size(); ++r)
    if (!vocab.image().contains(r)) {
      EXPECT_EQ(row(m, kEmbed, r), row(before, kEmbed, r)) << "row " << r;
      EXPECT_EQ(row(m, kHead, r), row(before, kHead, r)) << "row " << r;
    }
  const Model& after = m;
  const auto a = after.weights().tensor("model.norm.weight"), b = before.weights().tensor("model.norm.weight");
  EXPECT_TRUE(std::equal(a.begin(), a.end(), b.begin()));
  // The same seed, the same rows.
  Model again = Model::random(c, 3);
  init_image_rows_from_codebook(again, vocab, test_codebook(), 11, 0.02f);
  EXPECT_EQ(row(again, kEmbed, first + 5), row(m, kEmbed, first + 5));
}

TEST(CodebookEmbeddings, ACodebookOfAnotherSizeOrOfOnePatchIsRefused) {
  const Vocabulary vocab = Vocabulary::compose(5, 8);
  Model m = Model::random(one_layer(vocab, 8, 2), 1);
  EXPECT_THROW_WITH(init_image_rows_from_codebook(m, vocab, Codebook::Ones(6, 12), 1), Error, "the codebook has 6 codes, the vocabulary 8 image tokens");
  EXPECT_THROW_WITH(init_image_rows_from_codebook(m, vocab, Codebook::Ones(8, 12), 1), Error, "every code is the same patch");
}

}  // namespace
}  // namespace uniwm::worldmodel
