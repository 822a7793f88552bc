#pragma once
// A single image's activations, channels last (height x width x channels, row-major): the
// layout the convolution kernels read fastest and a 1x1 convolution sees as a plain matrix.
// The buffer comes from a pool and is not zeroed: every producer writes all of it.
#include <cstddef>

#include "worldmodel/buffer_pool.h"

namespace uniwm::worldmodel {

struct FeatureMap {
  int height = 0;
  int width = 0;
  int channels = 0;
  PooledBuffer data;  // contents unspecified until written

  FeatureMap() = default;
  FeatureMap(int h, int w, int c) : height(h), width(w), channels(c), data(static_cast<std::size_t>(h) * w * c) {}
  std::size_t pixels() const { return static_cast<std::size_t>(height) * width; }
  float* pixel(int y, int x) { return data.data() + (static_cast<std::size_t>(y) * width + x) * channels; }
  const float* pixel(int y, int x) const { return data.data() + (static_cast<std::size_t>(y) * width + x) * channels; }
};

}  // namespace uniwm::worldmodel
