#include "planner/image_pixel_map.h"

#include <cmath>

#include "worldmodel/error.h"
#include "worldmodel/safetensors.h"

namespace uniwm::planner {

using namespace worldmodel;

namespace {

constexpr const char* kEmbed = "model.embed_tokens.weight";
constexpr const char* kMap = "image_pixel_map";

// Each code's patch values, centred on the mean patch and scaled so that a row has unit norm on
// average: P's updates then move an embedding row about as much as a direct update of it does.
RowMatrix scaled_pixels(const Codebook& codebook) {
  const Eigen::RowVectorXf mean = codebook.colwise().mean();
  RowMatrix x = codebook.rowwise() - mean;
  const double rms_norm = std::sqrt(x.squaredNorm() / static_cast<double>(x.rows()));
  if (!(rms_norm > 0)) throw Error("image pixel map: every code of the codebook is the same patch");
  return x * static_cast<float>(1.0 / rms_norm);
}

}  // namespace

ImagePixelMap::ImagePixelMap(const Codebook& codebook, Segment image_ids, int hidden, const AdamWConfig& optimizer)
    : pixels_(scaled_pixels(codebook)), ids_(image_ids) {
  if (codebook.rows() != image_ids.size)
    throw Error("image pixel map: the codebook has " + std::to_string(codebook.rows()) + " codes, the vocabulary " +
                std::to_string(image_ids.size) + " image tokens");
  map_.declare(kMap, {hidden, static_cast<std::int64_t>(codebook.cols())});
  map_.allocate();
  grads_ = map_.zeros_like();
  optimizer_.emplace(map_, optimizer);
}

void ImagePixelMap::step(const ParameterSet& grads, ParameterSet& weights) {
  const ConstMatrixMap g = grads.matrix(kEmbed);
  MatrixMap e = weights.matrix(kEmbed);
  if (g.cols() != map_.matrix(kMap).rows() || e.rows() < ids_.offset + ids_.size)
    throw Error("image pixel map: embed_tokens is " + std::to_string(e.rows()) + " x " + std::to_string(e.cols()) + ", the map expects " +
                std::to_string(map_.matrix(kMap).rows()) + " columns and image ids up to " + std::to_string(ids_.offset + ids_.size));
  // dL/dP = sum over codes of dL/dE[code] x[code]^T
  grads_.matrix(kMap).noalias() = g.middleRows(ids_.offset, ids_.size).transpose() * pixels_;
  const RowMatrix before = map_.matrix(kMap);
  optimizer_->step(map_, grads_);
  const RowMatrix change = map_.matrix(kMap) - before;
  e.middleRows(ids_.offset, ids_.size).noalias() += pixels_ * change.transpose();
}

void ImagePixelMap::save(const std::filesystem::path& dir) const {
  SafetensorsWriter w;
  w.set_metadata("uniwm.image_pixel_map", "1");
  w.add_f32(kMap, map_.info(kMap).shape, map_.tensor(kMap));
  w.write(dir / kFile);
  optimizer_->save(dir / kOptimizerFile);
}

void ImagePixelMap::load(const std::filesystem::path& dir) {
  const std::filesystem::path file = dir / kFile;
  if (!std::filesystem::exists(file))
    throw Error("image pixel map: " + file.string() + " is missing (the checkpoint was trained without 'image_pixel_map_lr')");
  const SafetensorsFile f(file);
  f.expect_shape(kMap, map_.info(kMap).shape);
  const auto values = f.read_f32(kMap);
  std::copy(values.begin(), values.end(), map_.tensor(kMap).begin());
  optimizer_->load(dir / kOptimizerFile);
}

}  // namespace uniwm::planner
