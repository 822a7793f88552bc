#include "worldmodel/action_tokenizer.h"

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

nlohmann::json ActionBinConfig::to_json() const {
  nlohmann::json d = nlohmann::json::array();
  for (const auto& dim : dims) d.push_back({{"name", dim.name}, {"range", dim.range}});
  return {{"bin_size", bin_size}, {"dims", d}};
}

ActionBinConfig ActionBinConfig::from_json(const nlohmann::json& j, const std::string& where) {
  ActionBinConfig c;
  try {
    c.bin_size = j.at("bin_size").get<double>();
    c.dims.clear();
    for (const auto& d : j.at("dims")) c.dims.push_back({d.at("name").get<std::string>(), d.at("range").get<double>()});
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": invalid action bin config: " + e.what());
  }
  c.validate(where);
  return c;
}

void ActionBinConfig::validate(const std::string& where) const {
  if (!(bin_size > 0.0) || !std::isfinite(bin_size)) throw Error(where + ": action bin_size must be positive");
  if (dims.empty()) throw Error(where + ": action config has no dimensions");
  for (std::size_t i = 0; i < dims.size(); ++i) {
    const auto& d = dims[i];
    if (d.name.empty() || d.name.find_first_of("<>_, :") != std::string::npos)
      throw Error(where + ": action dimension " + std::to_string(i) + " has invalid name '" + d.name + "'");
    if (!(d.range >= 0.0) || !std::isfinite(d.range))
      throw Error(where + ": action dimension '" + d.name + "' has invalid range");
    for (std::size_t k = 0; k < i; ++k)
      if (dims[k].name == d.name) throw Error(where + ": duplicate action dimension '" + d.name + "'");
  }
}

namespace {

// floor(q) where q = |v| / b is first rounded to 1e-9, so 0.29 / 0.01 = 28.999999999999996
// gives 29 and not 28 (the pitfall of the published code).
long long robust_floor(double q) { return static_cast<long long>(std::floor(std::round(q * 1e9) / 1e9)); }

}  // namespace

ActionBinTokenizer::ActionBinTokenizer(ActionBinConfig config) : config_(std::move(config)) {
  config_.validate("action bin config");
  for (const auto& d : config_.dims) {
    offsets_.push_back(total_);
    const int bins = static_cast<int>(robust_floor(d.range / config_.bin_size)) + 1;
    bins_.push_back(bins);
    total_ += 2 * bins;
  }
}

int ActionBinTokenizer::bins_per_sign(int dim) const { return bins_.at(dim); }

int ActionBinTokenizer::local_id(const ActionBin& bin) const {
  if (bin.dim < 0 || bin.dim >= dims() || bin.index < 0 || bin.index >= bins_[bin.dim])
    throw Error("action bin out of range (dim " + std::to_string(bin.dim) + ", index " + std::to_string(bin.index) + ")");
  return offsets_[bin.dim] + (bin.negative ? bins_[bin.dim] : 0) + bin.index;
}

ActionBin ActionBinTokenizer::bin_at(int id) const {
  if (id < 0 || id >= total_)
    throw Error("action token " + std::to_string(id) + " outside the action segment of " + std::to_string(total_));
  int dim = dims() - 1;
  while (offsets_[dim] > id) --dim;
  int rest = id - offsets_[dim];
  const bool negative = rest >= bins_[dim];
  if (negative) rest -= bins_[dim];
  return {dim, negative, rest};
}

ActionBin ActionBinTokenizer::bin_of(int dim, double value, bool* clamped) const {
  if (dim < 0 || dim >= dims()) throw Error("action dimension " + std::to_string(dim) + " out of range");
  if (!std::isfinite(value))
    throw Error("action value for '" + config_.dims[dim].name + "' is " + (std::isnan(value) ? "NaN" : "infinite"));
  long long idx = robust_floor(std::fabs(value) / config_.bin_size);
  const bool over = idx >= bins_[dim];
  if (over) idx = bins_[dim] - 1;
  if (clamped) *clamped = over;
  return {dim, value < 0.0, static_cast<int>(idx)};
}

std::vector<ActionBin> ActionBinTokenizer::encode(std::span<const double> action,
                                                  std::vector<ClampedValue>* clamped) const {
  if (static_cast<int>(action.size()) != dims())
    throw Error("action has " + std::to_string(action.size()) + " values, expected " + std::to_string(dims()));
  std::vector<ActionBin> out;
  for (int d = 0; d < dims(); ++d) {
    bool over = false;
    out.push_back(bin_of(d, action[d], &over));
    if (over && clamped) clamped->push_back({d, action[d]});
  }
  return out;
}

double ActionBinTokenizer::value_of(const ActionBin& bin) const {
  local_id(bin);  // validates
  const double v = bin.index * config_.bin_size;
  return bin.negative ? -v : v;
}

std::vector<double> ActionBinTokenizer::decode(std::span<const ActionBin> bins) const {
  std::vector<double> out;
  for (const auto& b : bins) out.push_back(value_of(b));
  return out;
}

std::string ActionBinTokenizer::token_text(const ActionBin& bin) const {
  local_id(bin);
  char num[16];
  std::snprintf(num, sizeof num, "%02d", bin.index);
  return "<" + config_.dims[bin.dim].name + (bin.negative ? "_neg_bin_" : "_pos_bin_") + num + ">";
}

std::optional<ActionBin> ActionBinTokenizer::parse_token(std::string_view text) const {
  if (text.size() < 3 || text.front() != '<' || text.back() != '>') return std::nullopt;
  text = text.substr(1, text.size() - 2);
  for (int d = 0; d < dims(); ++d) {
    const std::string& name = config_.dims[d].name;
    if (text.size() <= name.size() + 9 || text.substr(0, name.size()) != name) continue;
    std::string_view rest = text.substr(name.size());
    bool negative;
    if (rest.substr(0, 9) == "_pos_bin_") negative = false;
    else if (rest.substr(0, 9) == "_neg_bin_") negative = true;
    else continue;
    std::string_view digits = rest.substr(9);
    if (digits.size() < 2 || digits.size() > 6) return std::nullopt;
    int idx = 0;
    for (char c : digits) {
      if (c < '0' || c > '9') return std::nullopt;
      idx = idx * 10 + (c - '0');
    }
    if (idx >= bins_[d]) return std::nullopt;
    ActionBin bin{d, negative, idx};
    if (token_text(bin) != "<" + std::string(text) + ">") return std::nullopt;  // canonical form only
    return bin;
  }
  return std::nullopt;
}

std::string ActionBinTokenizer::action_text(std::span<const ActionBin> bins) const {
  std::string s = "Move by ";
  for (std::size_t i = 0; i < bins.size(); ++i) {
    if (i) s += ", ";
    s += config_.dims.at(bins[i].dim).name + ": " + token_text(bins[i]);
  }
  return s;
}

}  // namespace uniwm::worldmodel
