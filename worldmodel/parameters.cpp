#include "worldmodel/parameters.h"

#include "worldmodel/error.h"

namespace uniwm::worldmodel {

void ParameterSet::declare(const std::string& name, std::vector<std::int64_t> shape) {
  if (index_.count(name)) throw Error("parameter '" + name + "' declared twice");
  std::size_t n = 1;
  for (auto d : shape) n *= static_cast<std::size_t>(d);
  const std::size_t offset = infos_.empty() ? 0 : infos_.back().offset + infos_.back().size;
  index_[name] = infos_.size();
  infos_.push_back({name, std::move(shape), offset, n});
}

void ParameterSet::allocate() {
  data_.assign(infos_.empty() ? 0 : infos_.back().offset + infos_.back().size, 0.0f);
}

const ParameterInfo& ParameterSet::info(const std::string& name) const {
  auto it = index_.find(name);
  if (it == index_.end()) throw Error("no parameter named '" + name + "'");
  return infos_[it->second];
}

std::span<float> ParameterSet::tensor(const std::string& name) {
  const auto& i = info(name);
  return {data_.data() + i.offset, i.size};
}

std::span<const float> ParameterSet::tensor(const std::string& name) const {
  const auto& i = info(name);
  return {data_.data() + i.offset, i.size};
}

MatrixMap ParameterSet::matrix(const std::string& name) {
  const auto& i = info(name);
  const Eigen::Index rows = i.shape.size() >= 2 ? i.shape[0] : 1;
  return MatrixMap(data_.data() + i.offset, rows, static_cast<Eigen::Index>(i.size) / std::max<Eigen::Index>(rows, 1));
}

ConstMatrixMap ParameterSet::matrix(const std::string& name) const {
  const auto& i = info(name);
  const Eigen::Index rows = i.shape.size() >= 2 ? i.shape[0] : 1;
  return ConstMatrixMap(data_.data() + i.offset, rows, static_cast<Eigen::Index>(i.size) / std::max<Eigen::Index>(rows, 1));
}

ParameterSet ParameterSet::zeros_like() const {
  ParameterSet p;
  p.infos_ = infos_;
  p.index_ = index_;
  p.allocate();
  return p;
}

}  // namespace uniwm::worldmodel
