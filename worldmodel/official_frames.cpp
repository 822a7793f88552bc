#include "worldmodel/official_frames.h"

#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/official_prompt.h"

namespace uniwm::worldmodel::official {

std::vector<int> FramedImageTokenizer::encode(const cv::Mat& image) const { return inner_->encode(frame(image)); }

cv::Mat FramedImageTokenizer::preprocess(const cv::Mat& image) const { return inner_->preprocess(frame(image)); }

std::unique_ptr<ImageTokenizer> load_framed_image_tokenizer(const std::filesystem::path& dir) {
  return std::make_unique<FramedImageTokenizer>(ChameleonVqgan::load(dir, kImageSize));
}

}  // namespace uniwm::worldmodel::official
