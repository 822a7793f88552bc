#pragma once
// The Hugging Face ChameleonImageProcessor's steps, so that an image reaches the VQGAN as it
// did in training: alpha blended onto white, shortest edge resized with Pillow's filter,
// centre crop, x * rescale_factor then (x - mean) / std; and the way back for generated
// pixels: (y * std + mean) / rescale_factor, clamped to [0, 255] and truncated.
#include <array>
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "worldmodel/feature_map.h"
#include "worldmodel/pillow_resample.h"

namespace uniwm::worldmodel {

struct ChameleonImageProcessor {
  int shortest_edge = 512;
  int crop_height = 512, crop_width = 512;
  PillowFilter resample = PillowFilter::Lanczos;
  float rescale_factor = 0.0078f;
  std::array<float, 3> image_mean{1.0f, 1.0f, 1.0f};  // RGB
  std::array<float, 3> image_std{1.0f, 1.0f, 1.0f};

  // preprocessor_config.json of a model folder; the defaults above when it is absent.
  static ChameleonImageProcessor load(const std::filesystem::path& dir);
  // Square output of `size` (UniWM runs the processor at 448 instead of 512).
  void set_size(int size);

  // Any 8-bit image of 1, 3 (BGR) or 4 (BGRA) channels -> resized and cropped 8-bit BGR.
  cv::Mat resize_and_crop(const cv::Mat& image) const;
  // The cropped image -> the encoder's input (RGB, channels last).
  FeatureMap normalize(const cv::Mat& cropped_bgr) const;
  // Decoder output (RGB, channels last) -> 8-bit BGR.
  cv::Mat to_image(const FeatureMap& pixels) const;
};

// HF's blend_rgba and convert("RGB"): 4 channels are blended onto white, 1 channel is
// replicated; 3 channels pass. `what` names the image in errors.
cv::Mat to_bgr_like_hf(const cv::Mat& image, const std::string& what);
// Reads any image file OpenCV can decode (8-bit; alpha kept for to_bgr_like_hf).
cv::Mat read_image_any(const std::filesystem::path& path);

}  // namespace uniwm::worldmodel
