#pragma once
// Autoregressive generation: greedy, temperature, top-k and top-p sampling (seeded), with
// constrained decoding by allowed-id sets per generated position.
#include <cstdint>
#include <random>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "worldmodel/code_choice.h"
#include "worldmodel/transformer.h"
#include "worldmodel/vocabulary.h"

namespace uniwm::worldmodel {

struct SamplingParams {
  float temperature = 0.0f;  // <= 0: greedy
  int top_k = 0;             // 0: off
  float top_p = 1.0f;        // 1: off
  std::uint64_t seed = 0;
  bool operator==(const SamplingParams&) const = default;
};

// A union of id ranges; empty means every id. Ranges may be put in groups: the sampler then
// first decides the group by its total probability, then the token inside it. That is how
// "Stop" (one token) competes fairly with "move" (spread over hundreds of bin tokens).
class AllowedIds {
 public:
  static AllowedIds any() { return {}; }
  AllowedIds& add(Segment s, int group = 0) {
    ranges_.push_back(s);
    groups_.push_back(group);
    return *this;
  }
  AllowedIds& add(int id, int group = 0) { return add(Segment{id, 1}, group); }
  // Multiplies a group's probability mass before the group is decided (1 by default): a
  // decision threshold for two groups, e.g. Stop only when its share is above a given value.
  AllowedIds& weigh_group(int group, double weight);
  double group_weight(int group) const;
  bool unrestricted() const { return ranges_.empty(); }
  bool allows(int id) const;
  bool grouped() const;
  const std::vector<Segment>& ranges() const { return ranges_; }
  const std::vector<int>& groups() const { return groups_; }

 private:
  std::vector<Segment> ranges_;
  std::vector<int> groups_;
  std::vector<std::pair<int, double>> group_weights_;
};

// Which ids each generated position admits, and when the output is complete.
class DecodingConstraint {
 public:
  virtual ~DecodingConstraint() = default;
  virtual AllowedIds allowed(std::span<const int> generated) const = 0;
  virtual bool done(std::span<const int> generated) const = 0;
  // Greedy decoding only: a constraint may pick the token itself from the row of logits (a
  // decision rule other than the most likely id); nothing means the sampler's argmax.
  virtual std::optional<int> choose(std::span<const float> /*logits*/, std::span<const int> /*generated*/) const {
    return std::nullopt;
  }
};

// How greedy decoding picks a bin inside an action dimension. Mode: the most likely bin (the
// paper's argmax). Median: the bin at the median of the dimension's predicted value
// distribution. Mean: the bin of the distribution's expected value. With 0.01-wide bins a turn
// spreads its mass over many bins while going straight piles it on a few, so the mode says
// "straight" even when more of the mass says "turn" one way than the other; when the straight
// bins still hold the middle of the mass, so does the median, and only the mean leans the way
// the mass does.
enum class BinChoice { Mode, Median, Mean };
BinChoice bin_choice_from(const std::string& name, const std::string& where);  // "mode" | "median" | "mean"
std::string to_string(BinChoice choice);

// Everything that decides how a role's output is decoded. It travels with every generate
// request, so a remote backbone decodes exactly as an in-process one.
struct DecodingSettings {
  SamplingParams sampling;      // greedy by default
  double stop_threshold = 0.5;  // see ActionConstraint
  BinChoice bins = BinChoice::Mode;
  CodeChoice codes = CodeChoice::Mode;  // the image substep's (see code_choice.h)
  // Throws naming the field as PREFIX.stop_threshold, PREFIX.sampling.top_p, ...
  void validate(const std::string& prefix) const;
  bool operator==(const DecodingSettings&) const = default;
};

// Values set on a command line that replace a model folder's decoding settings.
struct DecodingOverrides {
  std::optional<double> stop_threshold;
  std::optional<BinChoice> bins;
  std::optional<CodeChoice> codes;
  std::optional<float> temperature, top_p;
  std::optional<int> top_k;
  std::optional<std::uint64_t> seed;
  void apply(DecodingSettings& settings) const;
};

// The action substep: one bin token of each dimension in order, or Stop as the first token.
class ActionConstraint final : public DecodingConstraint {
 public:
  // stop_threshold: Stop is chosen when its probability against the total of the first
  // dimension's bins exceeds this (0.5: the more likely of the two, i.e. plain argmax).
  explicit ActionConstraint(const Vocabulary& vocab, double stop_threshold = 0.5, BinChoice bins = BinChoice::Mode);
  AllowedIds allowed(std::span<const int> generated) const override;
  bool done(std::span<const int> generated) const override;
  std::optional<int> choose(std::span<const float> logits, std::span<const int> generated) const override;
  // Stop's share of the probability mass of Stop and the first dimension's bins: what the
  // first position's decision compares with the threshold.
  double stop_share(std::span<const float> logits) const;

 private:
  const Vocabulary& vocab_;
  double stop_threshold_;
  double stop_weight_;
  BinChoice bins_;
};

// The image substep: begin-of-image, exactly n image codes, end-of-image. NearestMean needs
// the image tokenizer's codebook (one row per image code of the vocabulary).
class ImageConstraint final : public DecodingConstraint {
 public:
  ImageConstraint(const Vocabulary& vocab, int image_tokens, CodeChoice codes = CodeChoice::Mode, const Codebook* codebook = nullptr);
  AllowedIds allowed(std::span<const int> generated) const override;
  bool done(std::span<const int> generated) const override;
  std::optional<int> choose(std::span<const float> logits, std::span<const int> generated) const override;

 private:
  const Vocabulary& vocab_;
  int n_;
  CodeChoice codes_;
  const Codebook* codebook_;
};

// Hugging Face Chameleon's "interleaved-text-image" generation, which the official UniWM code
// runs for both substeps. Text is free but holds no image codes and no <eoi>; <boi> opens an
// image of exactly `image_tokens` codes that <eoi> closes, and is refused once fewer than
// image_tokens + 1 of the max_new positions are left; generation ends at a stop id outside an
// image, or after max_new tokens. end_after_image: the output ends at the image's <eoi> (the
// official code samples on to max_new, but never reads what follows its first image).
class InterleavedConstraint final : public DecodingConstraint {
 public:
  InterleavedConstraint(const Vocabulary& vocab, int image_tokens, int max_new, std::vector<int> stop_ids, bool end_after_image);
  AllowedIds allowed(std::span<const int> generated) const override;
  bool done(std::span<const int> generated) const override;
  // Where the image opened in `generated` (its <boi>), or -1.
  int image_begin(std::span<const int> generated) const;

 private:
  const Vocabulary& vocab_;
  int n_;
  int max_new_;
  std::vector<int> stop_;
  bool end_after_image_;
};

// Free generation until a stop id or a length limit.
class FreeConstraint final : public DecodingConstraint {
 public:
  FreeConstraint(int max_new, std::vector<int> stop_ids) : max_new_(max_new), stop_(std::move(stop_ids)) {}
  AllowedIds allowed(std::span<const int>) const override { return AllowedIds::any(); }
  bool done(std::span<const int> generated) const override;

 private:
  int max_new_;
  std::vector<int> stop_;
};

class Sampler {
 public:
  explicit Sampler(SamplingParams params) : params_(params), rng_(params.seed) {}
  bool greedy() const { return params_.temperature <= 0.0f; }
  // Picks an id among the allowed ones from one row of logits.
  int sample(std::span<const float> logits, const AllowedIds& allowed);

 private:
  SamplingParams params_;
  std::mt19937_64 rng_;
};

// Prefills the prompt (appending to the cache), then generates until the constraint is done.
// Every generated token ends up in the cache, so a caller can continue the sequence.
std::vector<int> generate(const Transformer& model, KvCache& cache, std::span<const int> prompt,
                          const DecodingConstraint& constraint, Sampler& sampler,
                          const AttentionMemory* memory = nullptr, int max_new = 1 << 16);

}  // namespace uniwm::worldmodel
