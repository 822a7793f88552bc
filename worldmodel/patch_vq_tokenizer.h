#pragma once
// A patch codebook image tokenizer: the image is cut into P x P patches and each patch is
// replaced by the nearest of K codebook vectors, learned by k-means++ (OpenCV's cv::kmeans).
#include <cstdint>
#include <filesystem>
#include <vector>

#include "worldmodel/image_tokenizer.h"

namespace uniwm::worldmodel {

struct PatchVqConfig {
  int image_size = 64;
  int patch_size = 8;
  int codebook_size = 1024;
  int kmeans_iterations = 20;
  std::uint64_t seed = 0;
};

class PatchVqTokenizer final : public ImageTokenizer {
 public:
  static constexpr const char* kKind = "patch_vq";

  PatchVqTokenizer(int image_size, int patch_size, Codebook codebook);
  // Learns the codebook from the patches of the given images (any size; 8-bit BGR).
  static PatchVqTokenizer train(const std::vector<cv::Mat>& images, const PatchVqConfig& config);
  static PatchVqTokenizer load(const std::filesystem::path& path);
  void save(const std::filesystem::path& path) const;

  std::string kind() const override { return kKind; }
  int image_size() const override { return image_size_; }
  int tokens_per_image() const override { return grid_ * grid_; }
  int codebook_size() const override { return static_cast<int>(codebook_.rows()); }
  const Codebook& codebook() const override { return codebook_; }
  int patch_size() const { return patch_size_; }

  std::vector<int> encode(const cv::Mat& image) const override;
  cv::Mat decode(std::span<const int> ids) const override;
  cv::Mat preprocess(const cv::Mat& image) const override;

 private:
  // Patch vectors of a preprocessed image: rows = patches in raster order, RGB in [0, 1].
  Codebook patches_of(const cv::Mat& square) const;
  int image_size_;
  int patch_size_;
  int grid_;
  Codebook codebook_;
  Eigen::VectorXf codebook_sq_norms_;
};

}  // namespace uniwm::worldmodel
