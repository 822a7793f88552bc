#pragma once
// A 2-D convolution with bias over channels-last feature maps, computed by oneDNN. The weights
// are reordered once per input size into the layout oneDNN picks for this machine, and the
// primitive is kept, so repeated images of one size pay only for the arithmetic.
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <tuple>
#include <vector>

#include "worldmodel/feature_map.h"

namespace uniwm::worldmodel {

struct ConvGeometry {
  int in_channels = 0;
  int out_channels = 0;
  int kernel = 3;
  int stride = 1;
  // Zero padding per side; PyTorch's padding=1 is {1, 1, 1, 1}, Chameleon's downsampling
  // pads only right and bottom {0, 0, 1, 1}.
  int pad_top = 1, pad_left = 1, pad_bottom = 1, pad_right = 1;

  static ConvGeometry same(int in, int out, int kernel);  // stride 1, output size = input size
};

class Conv2d {
 public:
  // weight: [out, in, kernel, kernel] (PyTorch's order), bias: [out]. `name` is used in errors.
  Conv2d(std::string name, ConvGeometry geometry, std::vector<float> weight, std::vector<float> bias);
  ~Conv2d();
  Conv2d(Conv2d&&) noexcept;
  Conv2d& operator=(Conv2d&&) noexcept;

  FeatureMap forward(const FeatureMap& in) const;
  // conv(in) + accumulator, accumulated in place (the residual connection without a copy).
  FeatureMap forward_add(const FeatureMap& in, FeatureMap accumulator) const;

  const ConvGeometry& geometry() const { return geometry_; }
  const std::string& name() const { return name_; }
  int output_size(int input_size, bool vertical) const;
  // Multiply-adds x 2 of every convolution run so far, all instances (for benchmarks).
  static std::uint64_t flops_executed();

 private:
  struct Plan;
  // oneDNN fixes a primitive's work split at creation, so plans are per thread count too.
  const Plan& plan_for(int height, int width, bool accumulate) const;
  std::unique_ptr<Plan> make_plan(int height, int width, bool accumulate) const;
  void run(const FeatureMap& in, FeatureMap& out, bool accumulate) const;

  std::string name_;
  ConvGeometry geometry_;
  std::vector<float> weight_;
  std::vector<float> bias_;
  mutable std::unique_ptr<std::mutex> mutex_;
  mutable std::map<std::tuple<int, int, bool, int>, std::unique_ptr<Plan>> plans_;  // h, w, sum, threads
};

}  // namespace uniwm::worldmodel
