#pragma once
// The paper's action bin tokens: each action dimension's value v becomes
// <{dim}_{pos|neg}_bin_{NN}> with NN = floor(|v| / b), b = 0.01 by default.
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace uniwm::worldmodel {

struct ActionDimension {
  std::string name;
  double range = 0.0;  // largest representable |value|
};

struct ActionBinConfig {
  std::vector<ActionDimension> dims{{"dx", 2.46}, {"dy", 2.46}, {"dyaw", 2.82}};
  double bin_size = 0.01;

  nlohmann::json to_json() const;
  static ActionBinConfig from_json(const nlohmann::json& j, const std::string& where);
  void validate(const std::string& where) const;
};

struct ActionBin {
  int dim = 0;
  bool negative = false;
  int index = 0;
  bool operator==(const ActionBin&) const = default;
};

// One value that did not fit its dimension's range and was clamped to the last bin.
struct ClampedValue {
  int dim;
  double value;
};

class ActionBinTokenizer {
 public:
  explicit ActionBinTokenizer(ActionBinConfig config = {});

  const ActionBinConfig& config() const { return config_; }
  int dims() const { return static_cast<int>(config_.dims.size()); }
  int bins_per_sign(int dim) const;  // indices 0 .. bins_per_sign - 1
  int total_tokens() const { return total_; }

  // Position of a bin inside the action segment: [dim][sign][index], contiguous.
  int local_id(const ActionBin& bin) const;
  ActionBin bin_at(int local_id) const;  // throws for ids outside the segment
  int dim_begin(int dim) const { return offsets_.at(dim); }
  int dim_end(int dim) const { return offsets_.at(dim) + 2 * bins_per_sign(dim); }

  // Bin of one value. NaN/Inf throw; values beyond the range clamp and set *clamped.
  ActionBin bin_of(int dim, double value, bool* clamped = nullptr) const;
  std::vector<ActionBin> encode(std::span<const double> action, std::vector<ClampedValue>* clamped = nullptr) const;
  double value_of(const ActionBin& bin) const;  // sign * index * bin_size
  std::vector<double> decode(std::span<const ActionBin> bins) const;

  std::string token_text(const ActionBin& bin) const;  // "<dx_pos_bin_29>"
  std::optional<ActionBin> parse_token(std::string_view text) const;
  // "Move by dx: <..>, dy: <..>, dyaw: <..>" (the paper's output text form).
  std::string action_text(std::span<const ActionBin> bins) const;

 private:
  ActionBinConfig config_;
  std::vector<int> bins_;
  std::vector<int> offsets_;
  int total_ = 0;
};

}  // namespace uniwm::worldmodel
