#include "worldmodel/generation.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <numeric>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

bool AllowedIds::allows(int id) const {
  if (ranges_.empty()) return true;
  for (const auto& r : ranges_)
    if (r.contains(id)) return true;
  return false;
}

bool AllowedIds::grouped() const {
  for (int g : groups_)
    if (g != groups_.front()) return true;
  return false;
}

AllowedIds& AllowedIds::weigh_group(int group, double weight) {
  if (!(weight >= 0.0) || !std::isfinite(weight)) throw Error("allowed ids: group weight must be finite and not negative");
  for (auto& [g, w] : group_weights_)
    if (g == group) {
      w = weight;
      return *this;
    }
  group_weights_.emplace_back(group, weight);
  return *this;
}

double AllowedIds::group_weight(int group) const {
  for (const auto& [g, w] : group_weights_)
    if (g == group) return w;
  return 1.0;
}

BinChoice bin_choice_from(const std::string& name, const std::string& where) {
  if (name == "mode") return BinChoice::Mode;
  if (name == "median") return BinChoice::Median;
  if (name == "mean") return BinChoice::Mean;
  throw Error(where + ": bin choice '" + name + "' is not 'mode', 'median' or 'mean'");
}

std::string to_string(BinChoice choice) {
  return choice == BinChoice::Median ? "median" : choice == BinChoice::Mean ? "mean" : "mode";
}

void DecodingOverrides::apply(DecodingSettings& d) const {
  if (stop_threshold) d.stop_threshold = *stop_threshold;
  if (bins) d.bins = *bins;
  if (codes) d.codes = *codes;
  if (temperature) d.sampling.temperature = *temperature;
  if (top_p) d.sampling.top_p = *top_p;
  if (top_k) d.sampling.top_k = *top_k;
  if (seed) d.sampling.seed = *seed;
}

void DecodingSettings::validate(const std::string& prefix) const {
  const auto field = [&](const char* name) { return "field '" + prefix + "." + name + "' "; };
  if (!(stop_threshold > 0.0 && stop_threshold < 1.0))
    throw Error(field("stop_threshold") + std::to_string(stop_threshold) + " is not inside (0, 1)");
  if (!std::isfinite(sampling.temperature)) throw Error(field("sampling.temperature") + "is not finite");
  if (sampling.top_k < 0) throw Error(field("sampling.top_k") + std::to_string(sampling.top_k) + " is negative");
  if (!(sampling.top_p > 0.0f && sampling.top_p <= 1.0f))
    throw Error(field("sampling.top_p") + std::to_string(sampling.top_p) + " is not inside (0, 1]");
}

ActionConstraint::ActionConstraint(const Vocabulary& vocab, double stop_threshold, BinChoice bins)
    : vocab_(vocab), stop_threshold_(stop_threshold), bins_(bins) {
  if (!(stop_threshold > 0.0 && stop_threshold < 1.0))
    throw Error("stop threshold " + std::to_string(stop_threshold) + " is not inside (0, 1)");
  // Stop wins when w * m_stop > m_move, i.e. when m_stop / (m_stop + m_move) > threshold.
  stop_weight_ = (1.0 - stop_threshold) / stop_threshold;
}

AllowedIds ActionConstraint::allowed(std::span<const int> generated) const {
  AllowedIds a;
  const int i = static_cast<int>(generated.size());
  a.add(vocab_.action_dim(i), 0);
  if (i == 0) {
    a.add(vocab_.stop(), 1);  // Stop against the total mass of the first dimension's bins
    if (stop_weight_ != 1.0) a.weigh_group(1, stop_weight_);
  }
  return a;
}

double ActionConstraint::stop_share(std::span<const float> logits) const {
  const Segment s = vocab_.action_dim(0);
  if (s.offset + s.size > static_cast<int>(logits.size()) || vocab_.stop() >= static_cast<int>(logits.size()))
    throw Error("action constraint: the logits row is shorter than the vocabulary");
  double mx = logits[vocab_.stop()];
  for (int id = s.offset; id < s.offset + s.size; ++id) mx = std::max(mx, static_cast<double>(logits[id]));
  double move = 0;
  for (int id = s.offset; id < s.offset + s.size; ++id) move += std::exp(logits[id] - mx);
  const double stop = std::exp(logits[vocab_.stop()] - mx);
  return stop / (stop + move);
}

std::optional<int> ActionConstraint::choose(std::span<const float> logits, std::span<const int> generated) const {
  if (bins_ == BinChoice::Mode) return std::nullopt;
  const int dim = static_cast<int>(generated.size());
  if (dim == 0 && stop_share(logits) > stop_threshold_) return vocab_.stop();
  const Segment s = vocab_.action_dim(dim);
  if (s.offset + s.size > static_cast<int>(logits.size())) throw Error("action constraint: the logits row is shorter than the vocabulary");
  double mx = -1e30;
  for (int id = s.offset; id < s.offset + s.size; ++id) mx = std::max(mx, static_cast<double>(logits[id]));
  double move = 0;
  for (int id = s.offset; id < s.offset + s.size; ++id) move += std::exp(logits[id] - mx);
  const int n = vocab_.actions().bins_per_sign(dim);
  if (bins_ == BinChoice::Mean) {
    double sum = 0;
    for (const bool negative : {true, false})
      for (int k = 0; k < n; ++k) {
        const ActionBin bin{dim, negative, k};
        sum += std::exp(logits[vocab_.action_token(bin)] - mx) * vocab_.actions().value_of(bin);
      }
    return vocab_.action_token(vocab_.actions().bin_of(dim, sum / move));
  }
  // Walk the bins in value order (most negative first) until half the mass is behind.
  double behind = 0;
  auto walk = [&](bool negative, int index) -> std::optional<int> {
    const int id = vocab_.action_token({dim, negative, index});
    behind += std::exp(logits[id] - mx);
    if (behind >= 0.5 * move) return id;
    return std::nullopt;
  };
  for (int k = n - 1; k >= 0; --k)
    if (auto id = walk(true, k)) return id;
  for (int k = 0; k < n; ++k)
    if (auto id = walk(false, k)) return id;
  return vocab_.action_token({dim, false, n - 1});
}

bool ActionConstraint::done(std::span<const int> generated) const {
  if (!generated.empty() && generated[0] == vocab_.stop()) return true;
  return static_cast<int>(generated.size()) >= vocab_.actions().dims();
}

ImageConstraint::ImageConstraint(const Vocabulary& vocab, int image_tokens, CodeChoice codes, const Codebook* codebook)
    : vocab_(vocab), n_(image_tokens), codes_(codes), codebook_(codebook) {
  if (codes == CodeChoice::Mode) return;
  if (!codebook) throw Error("image code choice " + to_string(codes) + " needs the image tokenizer's codebook, and none was given");
  if (codebook->rows() != vocab.image().size)
    throw Error("image code choice " + to_string(codes) + ": the codebook has " + std::to_string(codebook->rows()) +
                " codes and the vocabulary " + std::to_string(vocab.image().size));
}

std::optional<int> ImageConstraint::choose(std::span<const float> logits, std::span<const int> generated) const {
  const int i = static_cast<int>(generated.size());
  if (codes_ == CodeChoice::Mode || i == 0 || i > n_) return std::nullopt;
  const Segment s = vocab_.image();
  if (s.offset + s.size > static_cast<int>(logits.size())) throw Error("image constraint: the logits row is shorter than the vocabulary");
  // In code order: an Anole vocabulary numbers its image ids in another order than its codes.
  std::vector<float> by_code(static_cast<std::size_t>(s.size));
  for (int code = 0; code < s.size; ++code) by_code[static_cast<std::size_t>(code)] = logits[static_cast<std::size_t>(vocab_.image_token(code))];
  return vocab_.image_token(nearest_expected_code(by_code, *codebook_));
}

AllowedIds ImageConstraint::allowed(std::span<const int> generated) const {
  const int i = static_cast<int>(generated.size());
  AllowedIds a;
  if (i == 0) a.add(vocab_.begin_image());
  else if (i <= n_) a.add(vocab_.image());
  else a.add(vocab_.end_image());
  return a;
}

bool ImageConstraint::done(std::span<const int> generated) const {
  return static_cast<int>(generated.size()) >= n_ + 2;
}

InterleavedConstraint::InterleavedConstraint(const Vocabulary& vocab, int image_tokens, int max_new, std::vector<int> stop_ids,
                                             bool end_after_image)
    : vocab_(vocab), n_(image_tokens), max_new_(max_new), stop_(std::move(stop_ids)), end_after_image_(end_after_image) {
  if (image_tokens <= 0 || max_new <= 0) throw Error("interleaved generation: image tokens and max_new must be positive");
}

int InterleavedConstraint::image_begin(std::span<const int> generated) const {
  const auto it = std::find(generated.begin(), generated.end(), vocab_.begin_image());
  return it == generated.end() ? -1 : static_cast<int>(it - generated.begin());
}

namespace {

// Every id in [0, size) outside the `refused` segments.
AllowedIds all_but(int size, std::vector<Segment> refused) {
  std::sort(refused.begin(), refused.end(), [](const Segment& a, const Segment& b) { return a.offset < b.offset; });
  AllowedIds a;
  int from = 0;
  for (const Segment& r : refused) {
    if (r.offset > from) a.add(Segment{from, r.offset - from});
    from = std::max(from, r.offset + r.size);
  }
  if (size > from) a.add(Segment{from, size - from});
  return a;
}

}  // namespace

AllowedIds InterleavedConstraint::allowed(std::span<const int> generated) const {
  const int g = static_cast<int>(generated.size());
  const int boi = image_begin(generated);
  if (boi >= 0 && g <= boi + n_) return AllowedIds().add(vocab_.image());  // the image's window
  if (boi >= 0 && g == boi + n_ + 1) return AllowedIds().add(vocab_.end_image());
  // Text: no image codes, no <eoi>, and <boi> only while a whole image still fits.
  std::vector<Segment> refused = {vocab_.image(), Segment{vocab_.end_image(), 1}};
  if (g >= max_new_ - n_ - 1) refused.push_back(Segment{vocab_.begin_image(), 1});
  return all_but(vocab_.size(), refused);
}

bool InterleavedConstraint::done(std::span<const int> generated) const {
  const int g = static_cast<int>(generated.size());
  if (g == 0) return false;
  if (g >= max_new_) return true;
  const int boi = image_begin(generated);
  if (boi >= 0 && g <= boi + n_ + 1) return false;             // the image is open
  if (boi >= 0 && g == boi + n_ + 2) return end_after_image_;  // its <eoi> came last
  return std::find(stop_.begin(), stop_.end(), generated.back()) != stop_.end();
}

bool FreeConstraint::done(std::span<const int> generated) const {
  if (static_cast<int>(generated.size()) >= max_new_) return true;
  return !generated.empty() && std::find(stop_.begin(), stop_.end(), generated.back()) != stop_.end();
}

int Sampler::sample(std::span<const float> logits, const AllowedIds& allowed) {
  if (allowed.grouped()) {
    // Decide the group by its probability mass (argmax when greedy, else sampled), then the
    // token within that group.
    std::map<int, double> mass;
    double mx = -1e30;
    for (std::size_t r = 0; r < allowed.ranges().size(); ++r)
      for (int id = allowed.ranges()[r].offset; id < allowed.ranges()[r].offset + allowed.ranges()[r].size; ++id)
        if (id >= 0 && id < static_cast<int>(logits.size())) mx = std::max(mx, static_cast<double>(logits[id]));
    double total = 0;
    for (std::size_t r = 0; r < allowed.ranges().size(); ++r)
      for (int id = allowed.ranges()[r].offset; id < allowed.ranges()[r].offset + allowed.ranges()[r].size; ++id)
        if (id >= 0 && id < static_cast<int>(logits.size())) {
          const double p = std::exp((logits[id] - mx) / std::max(params_.temperature, 1.0f));
          mass[allowed.groups()[r]] += p;
        }
    for (auto& [g, m] : mass) {
      m *= allowed.group_weight(g);
      total += m;
    }
    int chosen = mass.begin()->first;
    if (params_.temperature <= 0.0f) {
      for (const auto& [g, m] : mass)
        if (m > mass[chosen]) chosen = g;
    } else {
      double u = std::uniform_real_distribution<double>(0.0, total)(rng_), cum = 0;
      for (const auto& [g, m] : mass)
        if ((cum += m) >= u) {
          chosen = g;
          break;
        }
    }
    AllowedIds inner;
    for (std::size_t r = 0; r < allowed.ranges().size(); ++r)
      if (allowed.groups()[r] == chosen) inner.add(allowed.ranges()[r]);
    return sample(logits, inner);
  }
  const int V = static_cast<int>(logits.size());
  std::vector<int> candidates;
  if (allowed.unrestricted()) {
    candidates.resize(V);
    std::iota(candidates.begin(), candidates.end(), 0);
  } else {
    for (const auto& r : allowed.ranges())
      for (int id = std::max(r.offset, 0); id < std::min(r.offset + r.size, V); ++id) candidates.push_back(id);
    std::sort(candidates.begin(), candidates.end());
    candidates.erase(std::unique(candidates.begin(), candidates.end()), candidates.end());
  }
  if (candidates.empty()) throw Error("sampler: no allowed id within the vocabulary of " + std::to_string(V));
  for (int id : candidates)
    if (!std::isfinite(logits[id])) throw Error("sampler: logit of id " + std::to_string(id) + " is not finite");
  if (params_.temperature <= 0.0f) {
    int best = candidates[0];
    for (int id : candidates)
      if (logits[id] > logits[best]) best = id;
    return best;
  }
  // Highest first; ties keep the lower id first so that the order is deterministic.
  std::stable_sort(candidates.begin(), candidates.end(), [&](int a, int b) { return logits[a] > logits[b]; });
  if (params_.top_k > 0 && static_cast<int>(candidates.size()) > params_.top_k) candidates.resize(params_.top_k);
  std::vector<double> p(candidates.size());
  const double mx = logits[candidates[0]];
  double z = 0.0;
  for (std::size_t i = 0; i < candidates.size(); ++i) z += (p[i] = std::exp((logits[candidates[i]] - mx) / params_.temperature));
  for (auto& x : p) x /= z;
  if (params_.top_p < 1.0f) {
    double cum = 0.0;
    std::size_t keep = 0;
    while (keep < p.size() && cum < params_.top_p) cum += p[keep++];
    keep = std::max<std::size_t>(keep, 1);
    p.resize(keep);
    candidates.resize(keep);
    for (auto& x : p) x /= cum;
  }
  const double u = std::uniform_real_distribution<double>(0.0, 1.0)(rng_);
  double cum = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    cum += p[i];
    if (u < cum) return candidates[i];
  }
  return candidates.back();
}

std::vector<int> generate(const Transformer& model, KvCache& cache, std::span<const int> prompt,
                          const DecodingConstraint& constraint, Sampler& sampler, const AttentionMemory* memory,
                          int max_new) {
  if (prompt.empty()) throw Error("generate: a prompt is required to obtain the next-token logits");
  std::vector<int> out;
  RowMatrix logits = model.forward(prompt, cache, memory, true);
  while (static_cast<int>(out.size()) < max_new) {
    const std::span<const float> row{logits.data(), static_cast<std::size_t>(logits.cols())};
    std::optional<int> chosen;
    if (sampler.greedy()) chosen = constraint.choose(row, out);
    const int id = chosen ? *chosen : sampler.sample(row, constraint.allowed(out));
    out.push_back(id);
    const bool finished = constraint.done(out);
    logits = model.forward(std::span<const int>(&out.back(), 1), cache, memory, true);
    if (finished) break;
  }
  return out;
}

}  // namespace uniwm::worldmodel
