#pragma once
// What the rest of the system knows of an image tokenizer. The patch codebook of this project
// and, later, the Chameleon VQGAN both implement it, so callers never change.
#include <Eigen/Core>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <span>
#include <string>
#include <vector>

namespace uniwm::worldmodel {

// Codebook embeddings, one row per code (float, row-major).
using Codebook = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

class ImageTokenizer {
 public:
  virtual ~ImageTokenizer() = default;
  virtual std::string kind() const = 0;
  virtual int image_size() const = 0;        // side of the square image the codes describe
  virtual int tokens_per_image() const = 0;  // raster order
  virtual int codebook_size() const = 0;
  virtual const Codebook& codebook() const = 0;  // for the codebook reconstruction loss

  // image: 8-bit, 3 channels, BGR (OpenCV's order), any size. Throws for anything else.
  virtual std::vector<int> encode(const cv::Mat& image) const = 0;
  // ids: exactly tokens_per_image() codes in [0, codebook_size()). Returns an 8-bit BGR image.
  virtual cv::Mat decode(std::span<const int> ids) const = 0;
  // The codes of this tokenizer's own decoding of `ids`, read back as a decoded view: what the
  // official code's _sanitize_generated_image does to every view before it enters a prompt.
  // encode(decode(ids)), unless camera frames go through a step (a frame) that decoded views skip.
  virtual std::vector<int> reencode(std::span<const int> ids) const { return encode(decode(ids)); }
  // The image as the tokenizer sees it before quantisation (crop + resize): what a
  // reconstruction is compared with.
  virtual cv::Mat preprocess(const cv::Mat& image) const = 0;
};

// Opens an image tokenizer: a Hugging Face Chameleon/Anole folder (recognised by its
// config.json) gives the VQGAN, a .safetensors file the implementation its metadata names.
// image_size > 0 sets the VQGAN's processor size (the patch codebook's size is fixed).
std::unique_ptr<ImageTokenizer> load_image_tokenizer(const std::filesystem::path& path, int image_size = 0);

// Reads an image file as 8-bit BGR; throws naming the file if it is unreadable or is not
// 3-channel 8-bit.
cv::Mat read_image(const std::filesystem::path& path);
// Checks that an image is 8-bit 3-channel and non-empty; `what` names it in the error.
void check_bgr_image(const cv::Mat& image, const std::string& what);
// Centre crop to a square, then resize to size x size (area interpolation when shrinking).
cv::Mat center_crop_resize(const cv::Mat& image, int size);

}  // namespace uniwm::worldmodel
