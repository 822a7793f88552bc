#pragma once
// A set of named float tensors in one contiguous buffer (llm.c style), so that gradients and
// optimizer state are buffers of the same layout and updates are flat loops.
#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <span>
#include <string>
#include <vector>

namespace uniwm::worldmodel {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatrixMap = Eigen::Map<RowMatrix>;
using ConstMatrixMap = Eigen::Map<const RowMatrix>;

struct ParameterInfo {
  std::string name;
  std::vector<std::int64_t> shape;
  std::size_t offset = 0;
  std::size_t size = 0;
};

class ParameterSet {
 public:
  // Adds a tensor to the layout; call before allocate().
  void declare(const std::string& name, std::vector<std::int64_t> shape);
  void allocate();  // zero-filled buffer for all declared tensors

  std::size_t size() const { return data_.size(); }
  float* data() { return data_.data(); }
  const float* data() const { return data_.data(); }
  std::span<float> values() { return data_; }
  std::span<const float> values() const { return data_; }

  const std::vector<ParameterInfo>& tensors() const { return infos_; }
  bool contains(const std::string& name) const { return index_.count(name) != 0; }
  const ParameterInfo& info(const std::string& name) const;
  std::span<float> tensor(const std::string& name);
  std::span<const float> tensor(const std::string& name) const;
  // 2-D view (1-D tensors are viewed as one row).
  MatrixMap matrix(const std::string& name);
  ConstMatrixMap matrix(const std::string& name) const;

  // A zero-filled set with the same layout (for gradients and optimizer moments).
  ParameterSet zeros_like() const;

 private:
  std::vector<ParameterInfo> infos_;
  std::map<std::string, std::size_t> index_;
  std::vector<float> data_;
};

}  // namespace uniwm::worldmodel
