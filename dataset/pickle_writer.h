#pragma once
// Writes a dict of float64 numpy arrays as a pickle (protocol 4) that Python's pickle and
// numpy (1.x and 2.x) load: numpy.core.multiarray._reconstruct + BUILD, raw little-endian data.
#include <Eigen/Core>
#include <string>
#include <utility>
#include <vector>

namespace uniwm::dataset {

struct NamedArray {
  std::string name;
  std::vector<std::int64_t> shape;
  std::vector<double> values;  // C order
};

std::string pickle_float64_dict(const std::vector<NamedArray>& arrays);

}  // namespace uniwm::dataset
