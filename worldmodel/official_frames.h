#pragma once
// The image tokenizer of an official UniWM model: the Chameleon VQGAN at 448 px, fed the
// frames the official navigation code makes (Pillow's default BICUBIC to 256 x 256 first,
// official::frame), so that an observation gives here the codes it gives there.
#include <filesystem>
#include <memory>

#include "worldmodel/image_tokenizer.h"

namespace uniwm::worldmodel::official {

class FramedImageTokenizer final : public ImageTokenizer {
 public:
  explicit FramedImageTokenizer(std::unique_ptr<ImageTokenizer> inner) : inner_(std::move(inner)) {}
  std::string kind() const override { return inner_->kind() + "+official_frames"; }
  int image_size() const override { return inner_->image_size(); }
  int tokens_per_image() const override { return inner_->tokens_per_image(); }
  int codebook_size() const override { return inner_->codebook_size(); }
  const Codebook& codebook() const override { return inner_->codebook(); }
  std::vector<int> encode(const cv::Mat& image) const override;
  cv::Mat decode(std::span<const int> ids) const override { return inner_->decode(ids); }
  // A decoded view is 448 px already: the official code re-reads it without the 256-px frame.
  std::vector<int> reencode(std::span<const int> ids) const override { return inner_->encode(inner_->decode(ids)); }
  cv::Mat preprocess(const cv::Mat& image) const override;

 private:
  std::unique_ptr<ImageTokenizer> inner_;
};

// The VQGAN of a Hugging Face Chameleon/Anole folder at kImageSize, behind official frames.
std::unique_ptr<ImageTokenizer> load_framed_image_tokenizer(const std::filesystem::path& dir);

}  // namespace uniwm::worldmodel::official
