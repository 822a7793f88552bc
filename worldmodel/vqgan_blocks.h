#pragma once
// The building blocks of the Chameleon VQGAN over channels-last feature maps: GroupNorm
// (32 groups, optional swish), the ResNet block, the single-head spatial attention block and
// nearest 2x upsampling. Convolutions go to oneDNN (conv2d.h); the rest is memory-bound
// elementwise work done here with Eigen.
#include <optional>
#include <string>
#include <vector>

#include "worldmodel/conv2d.h"
#include "worldmodel/feature_map.h"

namespace uniwm::worldmodel {

class TensorSource;

struct GroupNorm {
  std::string name;
  std::vector<float> weight, bias;
  int groups = 32;
  float eps = 1e-6f;
  // (x - mean) / sqrt(var + eps) * weight + bias per group, then x * sigmoid(x) when `swish`.
  FeatureMap forward(const FeatureMap& x, bool swish) const;
};

struct ResnetBlock {
  GroupNorm norm1, norm2;
  Conv2d conv1, conv2;
  std::optional<Conv2d> nin_shortcut;  // 1x1, when the channel count changes
  FeatureMap forward(const FeatureMap& x) const;
};

struct AttentionBlock {
  GroupNorm norm;
  Conv2d q, k, v, proj_out;
  FeatureMap forward(const FeatureMap& x) const;
};

FeatureMap upsample_nearest_2x(const FeatureMap& x);

// Reads blocks from a checkpoint (or random weights) under a prefix such as "model.vqmodel.encoder.".
class VqganWeights {
 public:
  VqganWeights(const TensorSource& source, std::string prefix) : source_(source), prefix_(std::move(prefix)) {}
  Conv2d conv(const std::string& name, ConvGeometry geometry) const;
  GroupNorm group_norm(const std::string& name, int channels) const;
  ResnetBlock resnet_block(const std::string& name, int in_channels, int out_channels) const;
  AttentionBlock attention_block(const std::string& name, int channels) const;
  std::vector<float> read(const std::string& name, const std::vector<std::int64_t>& shape) const;

 private:
  const TensorSource& source_;
  std::string prefix_;
};

}  // namespace uniwm::worldmodel
