#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "worldmodel/error.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::worldmodel {

void check_bgr_image(const cv::Mat& image, const std::string& what) {
  if (image.empty()) throw Error(what + ": empty image");
  if (image.depth() != CV_8U) throw Error(what + ": image depth is not 8-bit");
  if (image.channels() != 3)
    throw Error(what + ": image has " + std::to_string(image.channels()) + " channels, expected 3 (colour)");
}

cv::Mat read_image(const std::filesystem::path& path) {
  if (!std::filesystem::exists(path)) throw Error(path.string() + ": no such image file");
  cv::Mat image = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (image.empty()) throw Error(path.string() + ": unreadable image (not a supported format, or corrupt)");
  check_bgr_image(image, path.string());
  return image;
}

cv::Mat center_crop_resize(const cv::Mat& image, int size) {
  check_bgr_image(image, "center_crop_resize");
  const int side = std::min(image.cols, image.rows);
  const cv::Rect roi((image.cols - side) / 2, (image.rows - side) / 2, side, side);
  cv::Mat out;
  const int interpolation = side > size ? cv::INTER_AREA : cv::INTER_LINEAR;
  cv::resize(image(roi), out, cv::Size(size, size), 0, 0, interpolation);
  return out;
}

}  // namespace uniwm::worldmodel
