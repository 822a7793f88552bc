#pragma once
// Image resizing exactly as Pillow's Image.resize does it for 8-bit images (its two-pass
// convolution with fixed-point coefficients, libImaging/Resample.c). Written by hand because
// the images users train on went through Pillow, and no packaged C++ library reproduces its
// filters bit for bit (OpenCV's INTER_LANCZOS4 is a different, 8-tap kernel).
#include <opencv2/core.hpp>
#include <string>

namespace uniwm::worldmodel {

enum class PillowFilter { Bilinear, Bicubic, Lanczos };

// Pillow's resample numbers (Image.Resampling): 1 LANCZOS, 2 BILINEAR, 3 BICUBIC; throws
// naming `where` for any other.
PillowFilter pillow_filter_from_code(int code, const std::string& where);

// Resizes an 8-bit image of 1 to 4 channels (each channel on its own) to width x height,
// giving the same bytes as Pillow's image.resize((width, height), filter). The same size
// returns a copy, as Pillow does.
cv::Mat pillow_resize(const cv::Mat& image, int width, int height, PillowFilter filter);

}  // namespace uniwm::worldmodel
