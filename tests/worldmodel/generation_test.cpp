#include "worldmodel/generation.h"

#include <gtest/gtest.h>

#include <set>

#include "../test_util.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

struct Fixture {
  Vocabulary vocab;
  Model model;
  Fixture() : vocab(make_vocab()), model(Model::random(config_for(vocab), 21, 0.5f, 0.3f)) {}
  static Vocabulary make_vocab() {
    ActionBinConfig a;
    a.dims = {{"dx", 0.1}, {"dy", 0.1}, {"dyaw", 0.2}};
    return Vocabulary::compose(20, 16, a);
  }
  static ModelConfig config_for(const Vocabulary& v) {
    ModelConfig c;
    c.vocab_size = v.size();
    c.hidden_size = 32;
    c.intermediate_size = 64;
    c.num_hidden_layers = 2;
    c.num_attention_heads = 4;
    c.num_key_value_heads = 4;
    c.max_position_embeddings = 128;
    return c;
  }
};

const std::vector<int> kPrompt = {0, 9, 10, 11, 12};

TEST(Generation, GreedyFollowsTheArgmaxOfTheFullPass) {
  Fixture f;
  const Transformer tf(f.model);
  KvCache cache(f.model.config(), 128);
  Sampler greedy(SamplingParams{});
  const auto out = generate(tf, cache, kPrompt, FreeConstraint(6, {}), greedy);
  ASSERT_EQ(out.size(), 6u);
  std::vector<int> seq = kPrompt;
  for (int id : out) {
    KvCache fresh(f.model.config(), 128);
    const RowMatrix logits = tf.forward(seq, fresh);
    Eigen::Index best;
    logits.row(logits.rows() - 1).maxCoeff(&best);
    EXPECT_EQ(id, best);
    seq.push_back(id);
  }
  EXPECT_EQ(cache.length(), static_cast<int>(kPrompt.size() + out.size()));
}

TEST(Generation, SeededSamplingIsDeterministic) {
  Fixture f;
  const Transformer tf(f.model);
  auto run = [&](SamplingParams p) {
    KvCache cache(f.model.config(), 128);
    Sampler s(p);
    return generate(tf, cache, kPrompt, FreeConstraint(20, {}), s);
  };
  const SamplingParams hot{1.5f, 0, 1.0f, 7};
  EXPECT_EQ(run(hot), run(hot));
  SamplingParams other = hot;
  other.seed = 8;
  EXPECT_NE(run(hot), run(other));
  // top-k 1 and a tiny top-p both reduce to greedy.
  const auto greedy = run(SamplingParams{});
  EXPECT_EQ(run(SamplingParams{1.0f, 1, 1.0f, 3}), greedy);
  EXPECT_EQ(run(SamplingParams{1.0f, 0, 1e-6f, 3}), greedy);
}

TEST(Generation, TopKAndTopPRestrictTheCandidates) {
  // Logits 4 > 3 > 2 > 1 > ...: top-k 2 only ever yields ids 0 or 1.
  std::vector<float> logits = {4.0f, 3.0f, 2.0f, 1.0f, 0.0f, -1.0f};
  Sampler k2(SamplingParams{5.0f, 2, 1.0f, 1});
  std::set<int> seen;
  for (int i = 0; i < 500; ++i) seen.insert(k2.sample(logits, AllowedIds::any()));
  EXPECT_EQ(seen, (std::set<int>{0, 1}));
  // With temperature 1 the top two hold 0.64 + 0.24 of the mass: top-p 0.8 keeps both, no more.
  Sampler p8(SamplingParams{1.0f, 0, 0.8f, 2});
  seen.clear();
  for (int i = 0; i < 500; ++i) seen.insert(p8.sample(logits, AllowedIds::any()));
  EXPECT_EQ(seen, (std::set<int>{0, 1}));
  // Allowed ids win over the logits.
  Sampler g(SamplingParams{});
  EXPECT_EQ(g.sample(logits, AllowedIds().add(Segment{3, 3})), 3);
  EXPECT_THROW_WITH(g.sample(logits, AllowedIds().add(Segment{10, 2})), Error, "no allowed id");
  logits[1] = std::nanf("");
  EXPECT_THROW_WITH(g.sample(logits, AllowedIds::any()), Error, "id 1 is not finite");
}

TEST(Generation, ActionSubstepEmitsOneBinPerDimensionOrStop) {
  Fixture f;
  const Transformer tf(f.model);
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    KvCache cache(f.model.config(), 128);
    Sampler s(SamplingParams{3.0f, 0, 1.0f, seed});
    const auto out = generate(tf, cache, kPrompt, ActionConstraint(f.vocab), s);
    if (out.size() == 1) {
      EXPECT_EQ(out[0], f.vocab.stop());
      continue;
    }
    ASSERT_EQ(out.size(), 3u);
    for (int d = 0; d < 3; ++d) {
      EXPECT_TRUE(f.vocab.action_dim(d).contains(out[d])) << "seed " << seed << " dim " << d;
      EXPECT_EQ(f.vocab.action_bin(out[d]).dim, d);
    }
  }
}

TEST(Generation, ImageSubstepEmitsExactlyNCodesBetweenMarkers) {
  Fixture f;
  const Transformer tf(f.model);
  KvCache cache(f.model.config(), 128);
  Sampler s(SamplingParams{2.0f, 0, 1.0f, 5});
  const auto out = generate(tf, cache, kPrompt, ImageConstraint(f.vocab, 16), s);
  ASSERT_EQ(out.size(), 18u);
  EXPECT_EQ(out.front(), f.vocab.begin_image());
  EXPECT_EQ(out.back(), f.vocab.end_image());
  for (int i = 1; i <= 16; ++i) EXPECT_EQ(f.vocab.kind(out[i]), TokenKind::Image) << i;
}

// nearest_mean: the code nearest the expected codebook vector. Codes on a line (code k at k):
// 40 % on code 2, 30 % on 12 and 30 % on 14 put the mean at 8.6, so code 9 where the mode
// says 2; the markers and the positions outside the image stay the sampler's.
TEST(Generation, NearestMeanCodeChoiceTakesTheCodeNearestTheExpectedVector) {
  Fixture f;
  Codebook line(16, 2);
  for (int k = 0; k < 16; ++k) line.row(k) << static_cast<float>(k), 0.0f;
  std::vector<float> logits(static_cast<std::size_t>(f.vocab.size()), -30.0f);
  auto set = [&](int code, float p) { logits[static_cast<std::size_t>(f.vocab.image_token(code))] = std::log(p); };
  set(2, 0.4f);
  set(12, 0.3f);
  set(14, 0.3f);
  const std::vector<int> boi = {f.vocab.begin_image()};
  EXPECT_FALSE(ImageConstraint(f.vocab, 4).choose(logits, boi).has_value());  // mode: the sampler's argmax
  const ImageConstraint mean(f.vocab, 4, CodeChoice::NearestMean, &line);
  EXPECT_EQ(mean.choose(logits, boi), f.vocab.image_token(9));
  EXPECT_FALSE(mean.choose(logits, {}).has_value()) << "<boi> is not a code";
  EXPECT_FALSE(mean.choose(logits, std::vector<int>(5, f.vocab.image_token(0))).has_value()) << "<eoi> is not a code";
  // It is the code of least expected squared distance, checked by brute force on a 2-D book.
  Codebook plane = Codebook::Random(16, 2);
  std::vector<float> code_logits(16);
  for (int k = 0; k < 16; ++k) code_logits[static_cast<std::size_t>(k)] = std::sin(1.7f * static_cast<float>(k));
  double best = 1e30;
  int best_code = -1;
  for (int c = 0; c < 16; ++c) {
    double risk = 0, mass = 0;
    for (int k = 0; k < 16; ++k) {
      const double p = std::exp(code_logits[static_cast<std::size_t>(k)]);
      risk += p * (plane.row(c) - plane.row(k)).squaredNorm();
      mass += p;
    }
    if (risk / mass < best) best = risk / mass, best_code = c;
  }
  EXPECT_EQ(nearest_expected_code(code_logits, plane), best_code);
  // A whole image decodes with it, still exactly n codes between the markers.
  const Transformer tf(f.model);
  KvCache cache(f.model.config(), 128);
  Sampler greedy(SamplingParams{});
  const auto out = generate(tf, cache, kPrompt, ImageConstraint(f.vocab, 16, CodeChoice::NearestMean, &line), greedy);
  ASSERT_EQ(out.size(), 18u);
  EXPECT_EQ(out.front(), f.vocab.begin_image());
  EXPECT_EQ(out.back(), f.vocab.end_image());
  for (int i = 1; i <= 16; ++i) EXPECT_EQ(f.vocab.kind(out[i]), TokenKind::Image) << i;
  // Without a codebook, or with one of another size, it says so at once.
  EXPECT_THROW_WITH(ImageConstraint(f.vocab, 4, CodeChoice::NearestMean), Error, "needs the image tokenizer's codebook");
  const Codebook half = plane.topRows(8);
  EXPECT_THROW_WITH(ImageConstraint(f.vocab, 4, CodeChoice::NearestMean, &half), Error,
                    "the codebook has 8 codes and the vocabulary 16");
  EXPECT_THROW_WITH(nearest_expected_code(std::span<const float>(code_logits).first(8), plane), Error, "8 code logits for a codebook of 16");
  EXPECT_EQ(code_choice_from("nearest_mean", "cfg"), CodeChoice::NearestMean);
  EXPECT_EQ(to_string(CodeChoice::Mode), "mode");
  EXPECT_THROW_WITH(code_choice_from("mean", "uniwm.json: field 'decoding.image_code_choice'"), Error, "decoding.image_code_choice");
}

// Hugging Face Chameleon's interleaved-text-image rules, position by position: free text without
// image codes or <eoi>; <boi> only while a whole image still fits in max_new; then exactly n
// codes and <eoi>; stop ids end the text, not an image.
TEST(Generation, InterleavedGenerationFollowsChameleonsRules) {
  Fixture f;
  const Vocabulary& v = f.vocab;
  const int n = 16, max_new = n + 20, boi = v.begin_image(), eoi = v.end_image(), eos = v.eos();
  const InterleavedConstraint view(v, n, max_new, {eos}, true), text(v, n, n, {eos}, false);
  const int some_text = v.text().offset + 3, some_code = v.image().offset + 5;
  std::vector<int> g;
  AllowedIds a = view.allowed(g);
  EXPECT_TRUE(a.allows(boi) && a.allows(eos) && a.allows(some_text) && a.allows(v.action().offset));
  EXPECT_FALSE(a.allows(eoi));
  for (int c = 0; c < 16; ++c) EXPECT_FALSE(a.allows(v.image().offset + c)) << c;
  EXPECT_FALSE(a.allows(v.size())) << "past the vocabulary";
  // <boi> is allowed as the 19th token (index 18), refused from the 20th on: the image would not fit.
  g.assign(18, some_text);
  EXPECT_TRUE(view.allowed(g).allows(boi));
  g.push_back(some_text);
  EXPECT_FALSE(view.allowed(g).allows(boi));
  EXPECT_TRUE(view.allowed(g).allows(some_text));
  // A max_new too short for an image never opens one (the action substep: 128 < 785).
  EXPECT_FALSE(text.allowed({}).allows(boi));
  // Inside the image only codes, then only <eoi>.
  g = {some_text, some_text, boi};
  for (int k = 0; k < n; ++k) {
    a = view.allowed(g);
    EXPECT_TRUE(a.allows(some_code)) << k;
    EXPECT_FALSE(a.allows(eos) || a.allows(eoi) || a.allows(some_text) || a.allows(boi)) << k;
    EXPECT_FALSE(view.done(g)) << k;
    g.push_back(some_code);
  }
  a = view.allowed(g);
  EXPECT_TRUE(a.allows(eoi));
  EXPECT_FALSE(a.allows(some_code) || a.allows(eos));
  EXPECT_EQ(view.image_begin(g), 2);
  g.push_back(eoi);
  EXPECT_TRUE(view.done(g)) << "the view ends after its image";
  EXPECT_FALSE(InterleavedConstraint(v, n, max_new, {eos}, false).done(g)) << "the official generation samples on";
  // After the image: text again, no second image.
  a = view.allowed(g);
  EXPECT_TRUE(a.allows(some_text));
  EXPECT_FALSE(a.allows(boi) || a.allows(some_code) || a.allows(eoi));
  // A stop id ends text; max_new ends everything.
  EXPECT_TRUE(view.done(std::vector<int>{some_text, eos}));
  EXPECT_FALSE(view.done(std::vector<int>{some_text}));
  EXPECT_TRUE(view.done(std::vector<int>(max_new, some_text)));
  EXPECT_EQ(view.image_begin(std::vector<int>{some_text, eos}), -1);

  // Generated by a model: whatever it samples obeys the rules above.
  const Transformer tf(f.model);
  for (std::uint64_t seed = 0; seed < 10; ++seed) {
    KvCache cache(f.model.config(), 128);
    Sampler s(SamplingParams{3.0f, 0, 1.0f, seed});
    const auto out = generate(tf, cache, kPrompt, view, s, nullptr, max_new);
    ASSERT_LE(static_cast<int>(out.size()), max_new);
    const int b = view.image_begin(out);
    for (int i = 0; i < static_cast<int>(out.size()); ++i) {
      const bool inside = b >= 0 && i > b && i <= b + n;
      EXPECT_EQ(v.kind(out[i]) == TokenKind::Image, inside) << "seed " << seed << " at " << i;
    }
    if (b >= 0) {
      ASSERT_EQ(static_cast<int>(out.size()), b + n + 2) << "seed " << seed;
      EXPECT_LT(b, max_new - n - 1);
      EXPECT_EQ(out.back(), eoi);
    } else {
      EXPECT_TRUE(static_cast<int>(out.size()) == max_new || out.back() == eos) << "seed " << seed;
    }
  }
}

// Stop (one token) against moving (mass spread over many bins): the group with more mass wins.
TEST(Generation, GroupedDecisionComparesTotalMass) {
  std::vector<float> logits(10, 0.0f);
  logits[9] = 1.0f;  // Stop alone: e^1 = 2.7 against 8 bins of e^0 = 8
  AllowedIds a;
  a.add(Segment{0, 8}, 0).add(9, 1);
  Sampler greedy(SamplingParams{});
  EXPECT_LT(greedy.sample(logits, a), 8);
  AllowedIds ungrouped;
  ungrouped.add(Segment{0, 8}).add(9);
  EXPECT_EQ(greedy.sample(logits, ungrouped), 9);  // token-level argmax would stop
  logits[9] = 3.0f;  // e^3 = 20 > 8
  EXPECT_EQ(greedy.sample(logits, a), 9);
}

// Median bin choice: 40 % of dyaw's mass on one bin at zero, 60 % spread over ten bins of a
// left turn (bins 5..14). The mode says straight; the median says turn left, inside the spread.
TEST(Generation, MedianBinChoiceFollowsTheMassNotThePeak) {
  Fixture f;
  const int yaw_dim = f.vocab.actions().dims() - 1;
  std::vector<float> logits(static_cast<std::size_t>(f.vocab.size()), -30.0f);
  const float peak = std::log(0.4f), spread = std::log(0.06f);
  logits[static_cast<std::size_t>(f.vocab.action_token({yaw_dim, false, 0}))] = peak;
  for (int k = 5; k < 15; ++k) logits[static_cast<std::size_t>(f.vocab.action_token({yaw_dim, false, k}))] = spread;
  const std::vector<int> generated(static_cast<std::size_t>(yaw_dim), f.vocab.action_dim(0).offset);
  EXPECT_FALSE(ActionConstraint(f.vocab).choose(logits, generated).has_value());  // mode: the sampler's argmax
  Sampler greedy(SamplingParams{});
  EXPECT_EQ(greedy.sample(logits, ActionConstraint(f.vocab).allowed(generated)), f.vocab.action_token({yaw_dim, false, 0}));
  const auto median = ActionConstraint(f.vocab, 0.5, BinChoice::Median).choose(logits, generated);
  ASSERT_TRUE(median.has_value());
  // Cumulative from the most negative: 0.4 at bin 0, 0.46 at bin 5, 0.52 at bin 6.
  EXPECT_EQ(*median, f.vocab.action_token({yaw_dim, false, 6}));
  // Mirrored onto the negative side, the median is the mirrored bin.
  std::vector<float> mirrored(logits.size(), -30.0f);
  mirrored[static_cast<std::size_t>(f.vocab.action_token({yaw_dim, true, 0}))] = peak;
  for (int k = 5; k < 15; ++k) mirrored[static_cast<std::size_t>(f.vocab.action_token({yaw_dim, true, k}))] = spread;
  EXPECT_EQ(*ActionConstraint(f.vocab, 0.5, BinChoice::Median).choose(mirrored, generated), f.vocab.action_token({yaw_dim, true, 6}));
  // At the first position the Stop decision comes first, with the same threshold rule.
  std::vector<float> first(logits.size(), -30.0f);
  for (int k = 0; k < 7; ++k) first[static_cast<std::size_t>(f.vocab.action_token({0, false, k}))] = 0.0f;
  first[static_cast<std::size_t>(f.vocab.stop())] = 1.0f;  // e / (e + 7): 28 % of the mass
  EXPECT_EQ(*ActionConstraint(f.vocab, 0.2, BinChoice::Median).choose(first, {}), f.vocab.stop());
  const int moved = *ActionConstraint(f.vocab, 0.3, BinChoice::Median).choose(first, {});
  EXPECT_EQ(moved, f.vocab.action_token({0, false, 3}));  // seven equal bins 0..6: 3/7 at bin 2, 4/7 at bin 3
  EXPECT_EQ(bin_choice_from("median", "cfg"), BinChoice::Median);
  EXPECT_EQ(to_string(BinChoice::Mode), "mode");
  EXPECT_EQ(bin_choice_from("mean", "cfg"), BinChoice::Mean);
  EXPECT_EQ(to_string(BinChoice::Mean), "mean");
  EXPECT_THROW_WITH(bin_choice_from("average", "uniwm.json: field 'decoding.bin_choice'"), Error, "decoding.bin_choice");
}

// Mean bin choice: 30 % of dyaw's mass at zero, 45 % spread over a left turn (bins 10..18,
// 5 % each) and 25 % over a right turn (bins 10..14 negative). The mode and the median both say
// straight (the middle of the mass lies on the zero bin); the mean leans left, to the bin of
// 0.45 * 0.14 - 0.25 * 0.12 = 0.033 rad.
TEST(Generation, MeanBinChoiceLeansTheWayTheMassDoes) {
  Fixture f;
  const int yaw_dim = f.vocab.actions().dims() - 1;
  std::vector<float> logits(static_cast<std::size_t>(f.vocab.size()), -30.0f);
  auto set = [&](bool negative, int k, float p) { logits[static_cast<std::size_t>(f.vocab.action_token({yaw_dim, negative, k}))] = std::log(p); };
  set(false, 0, 0.30f);
  for (int k = 10; k < 19; ++k) set(false, k, 0.05f);
  for (int k = 10; k < 15; ++k) set(true, k, 0.05f);
  const std::vector<int> generated(static_cast<std::size_t>(yaw_dim), f.vocab.action_dim(0).offset);
  EXPECT_EQ(*ActionConstraint(f.vocab, 0.5, BinChoice::Median).choose(logits, generated), f.vocab.action_token({yaw_dim, false, 0}));
  const int mean = *ActionConstraint(f.vocab, 0.5, BinChoice::Mean).choose(logits, generated);
  EXPECT_EQ(mean, f.vocab.action_token({yaw_dim, false, 3}));
  // Mirrored, it leans right by as much.
  std::vector<float> mirrored(logits.size(), -30.0f);
  for (int k = 0; k < f.vocab.actions().bins_per_sign(yaw_dim); ++k) {
    mirrored[static_cast<std::size_t>(f.vocab.action_token({yaw_dim, true, k}))] = logits[static_cast<std::size_t>(f.vocab.action_token({yaw_dim, false, k}))];
    mirrored[static_cast<std::size_t>(f.vocab.action_token({yaw_dim, false, k}))] = logits[static_cast<std::size_t>(f.vocab.action_token({yaw_dim, true, k}))];
  }
  EXPECT_EQ(*ActionConstraint(f.vocab, 0.5, BinChoice::Mean).choose(mirrored, generated), f.vocab.action_token({yaw_dim, true, 3}));
  // The Stop decision still comes first.
  std::vector<float> first(logits.size(), -30.0f);
  for (int k = 0; k < 7; ++k) first[static_cast<std::size_t>(f.vocab.action_token({0, false, k}))] = 0.0f;
  first[static_cast<std::size_t>(f.vocab.stop())] = 1.0f;  // 28 % of the mass
  EXPECT_EQ(*ActionConstraint(f.vocab, 0.2, BinChoice::Mean).choose(first, {}), f.vocab.stop());
  EXPECT_EQ(*ActionConstraint(f.vocab, 0.3, BinChoice::Mean).choose(first, {}), f.vocab.action_token({0, false, 3}));  // mean of 0..6
}

// A stop threshold weighs the Stop group: Stop with 2.7 / 10.7 = 25 % of the mass stops under
// a 0.2 threshold and not under 0.3 or plain argmax.
TEST(Generation, StopThresholdMovesTheGroupDecision) {
  Fixture f;
  std::vector<float> logits(static_cast<std::size_t>(f.vocab.size()), -30.0f);
  const Segment dx = f.vocab.action_dim(0);
  for (int k = 0; k < 8; ++k) logits[static_cast<std::size_t>(dx.offset + k)] = 0.0f;
  logits[static_cast<std::size_t>(f.vocab.stop())] = 1.0f;
  Sampler greedy(SamplingParams{});
  EXPECT_NE(greedy.sample(logits, ActionConstraint(f.vocab).allowed({})), f.vocab.stop());
  EXPECT_NE(greedy.sample(logits, ActionConstraint(f.vocab, 0.3).allowed({})), f.vocab.stop());
  EXPECT_EQ(greedy.sample(logits, ActionConstraint(f.vocab, 0.2).allowed({})), f.vocab.stop());
  EXPECT_NEAR(ActionConstraint(f.vocab).stop_share(logits), std::exp(1.0) / (std::exp(1.0) + 8.0), 1e-6);
  // Later positions have no Stop, whatever the threshold.
  const int first = dx.offset;
  EXPECT_FALSE(ActionConstraint(f.vocab, 0.01).allowed(std::vector<int>{first}).allows(f.vocab.stop()));
  EXPECT_THROW_WITH(ActionConstraint(f.vocab, 0.0), Error, "stop threshold");
  EXPECT_THROW_WITH(ActionConstraint(f.vocab, 1.0), Error, "stop threshold");
  AllowedIds a;
  EXPECT_THROW(a.weigh_group(1, -1.0), Error);
  EXPECT_DOUBLE_EQ(a.weigh_group(1, 2.0).group_weight(1), 2.0);
  EXPECT_DOUBLE_EQ(a.group_weight(0), 1.0);
}

TEST(Generation, EmptyPromptIsAnError) {
  Fixture f;
  const Transformer tf(f.model);
  KvCache cache(f.model.config(), 128);
  Sampler s(SamplingParams{});
  EXPECT_THROW_WITH(generate(tf, cache, std::vector<int>{}, FreeConstraint(3, {}), s), Error, "prompt");
}

}  // namespace
}  // namespace uniwm::worldmodel
