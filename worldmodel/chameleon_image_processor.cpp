#include "worldmodel/chameleon_image_processor.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "worldmodel/error.h"
#include "worldmodel/json_file.h"

namespace uniwm::worldmodel {

namespace {

int positive_int(const nlohmann::json& j, const char* key, const std::string& where) {
  if (!j.contains(key) || !j.at(key).is_number_integer() || j.at(key).get<int>() <= 0)
    throw Error(where + ": field '" + key + "' must be a positive integer");
  return j.at(key).get<int>();
}

std::array<float, 3> three_floats(const nlohmann::json& j, const char* key, const std::string& where) {
  const auto& v = j.at(key);
  if (v.is_number()) return {v.get<float>(), v.get<float>(), v.get<float>()};
  if (!v.is_array() || v.size() != 3 || !v[0].is_number() || !v[1].is_number() || !v[2].is_number())
    throw Error(where + ": field '" + key + "' must be a number or 3 numbers");
  return {v[0].get<float>(), v[1].get<float>(), v[2].get<float>()};
}

void require_true(const nlohmann::json& j, const char* key, const std::string& where) {
  if (j.contains(key) && !(j.at(key).is_boolean() && j.at(key).get<bool>()))
    throw Error(where + ": field '" + key + "' is false; only the full Chameleon pipeline is supported");
}

}  // namespace

ChameleonImageProcessor ChameleonImageProcessor::load(const std::filesystem::path& dir) {
  ChameleonImageProcessor p;
  const auto path = dir / "preprocessor_config.json";
  if (!std::filesystem::exists(path)) return p;
  const std::string where = path.string();
  const nlohmann::json j = read_json_file(path, "image processor config");
  if (!j.is_object()) throw Error(where + ": not a JSON object");
  for (const char* key : {"do_resize", "do_center_crop", "do_rescale", "do_normalize", "do_convert_rgb"})
    require_true(j, key, where);
  if (j.contains("size")) p.shortest_edge = positive_int(j.at("size"), "shortest_edge", where + " size");
  if (j.contains("crop_size")) {
    p.crop_height = positive_int(j.at("crop_size"), "height", where + " crop_size");
    p.crop_width = positive_int(j.at("crop_size"), "width", where + " crop_size");
  }
  if (j.contains("resample")) {
    if (!j.at("resample").is_number_integer()) throw Error(where + ": field 'resample' must be an integer");
    p.resample = pillow_filter_from_code(j.at("resample").get<int>(), where);
  }
  if (j.contains("rescale_factor")) {
    if (!j.at("rescale_factor").is_number() || j.at("rescale_factor").get<double>() <= 0)
      throw Error(where + ": field 'rescale_factor' must be a positive number");
    p.rescale_factor = j.at("rescale_factor").get<float>();
  }
  if (j.contains("image_mean")) p.image_mean = three_floats(j, "image_mean", where);
  if (j.contains("image_std")) p.image_std = three_floats(j, "image_std", where);
  for (float s : p.image_std)
    if (!(s > 0)) throw Error(where + ": field 'image_std' must be positive");
  return p;
}

void ChameleonImageProcessor::set_size(int size) {
  if (size <= 0) throw Error("image processor: size " + std::to_string(size) + " is not positive");
  shortest_edge = crop_height = crop_width = size;
}

cv::Mat to_bgr_like_hf(const cv::Mat& image, const std::string& what) {
  if (image.empty()) throw Error(what + ": empty image");
  if (image.depth() != CV_8U) throw Error(what + ": image depth is not 8-bit");
  if (image.channels() == 3) return image;
  cv::Mat out;
  if (image.channels() == 1) {
    cv::cvtColor(image, out, cv::COLOR_GRAY2BGR);
    return out;
  }
  if (image.channels() != 4) throw Error(what + ": image has " + std::to_string(image.channels()) + " channels");
  // HF: alpha / 255 in float64, (1 - a) * 255 + a * c, truncated to uint8.
  out.create(image.rows, image.cols, CV_8UC3);
  for (int y = 0; y < image.rows; ++y) {
    const cv::Vec4b* src = image.ptr<cv::Vec4b>(y);
    cv::Vec3b* dst = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < image.cols; ++x) {
      const double a = src[x][3] / 255.0;
      for (int c = 0; c < 3; ++c) dst[x][c] = static_cast<std::uint8_t>((1 - a) * 255 + a * src[x][c]);
    }
  }
  return out;
}

cv::Mat read_image_any(const std::filesystem::path& path) {
  if (!std::filesystem::exists(path)) throw Error(path.string() + ": no such image file");
  cv::Mat image = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (image.empty()) throw Error(path.string() + ": unreadable image (not a supported format, or corrupt)");
  if (image.depth() != CV_8U) throw Error(path.string() + ": image depth is not 8-bit");
  return image;
}

cv::Mat ChameleonImageProcessor::resize_and_crop(const cv::Mat& image) const {
  const cv::Mat bgr = to_bgr_like_hf(image, "image processor");
  // HF get_resize_output_image_size: the short side becomes shortest_edge, the long side
  // int(shortest_edge * long / short).
  const bool wide = bgr.cols > bgr.rows;
  const int short_side = wide ? bgr.rows : bgr.cols, long_side = wide ? bgr.cols : bgr.rows;
  cv::Mat resized = bgr;
  if (short_side != shortest_edge) {
    const int new_long = static_cast<int>(static_cast<double>(shortest_edge) * long_side / short_side);
    resized = wide ? pillow_resize(bgr, new_long, shortest_edge, resample) : pillow_resize(bgr, shortest_edge, new_long, resample);
  }
  if (resized.rows < crop_height || resized.cols < crop_width)
    throw Error("image processor: resized image " + std::to_string(resized.cols) + "x" + std::to_string(resized.rows) +
                " is smaller than the crop " + std::to_string(crop_width) + "x" + std::to_string(crop_height));
  const int top = (resized.rows - crop_height) / 2, left = (resized.cols - crop_width) / 2;
  return resized(cv::Rect(left, top, crop_width, crop_height)).clone();
}

FeatureMap ChameleonImageProcessor::normalize(const cv::Mat& cropped) const {
  FeatureMap x(cropped.rows, cropped.cols, 3);
  for (int y = 0; y < cropped.rows; ++y) {
    const cv::Vec3b* src = cropped.ptr<cv::Vec3b>(y);
    for (int xx = 0; xx < cropped.cols; ++xx) {
      float* dst = x.pixel(y, xx);
      for (int c = 0; c < 3; ++c) {
        // HF rescales in float64 and casts to float32, then normalises in float32.
        const float scaled = static_cast<float>(static_cast<double>(src[xx][2 - c]) * static_cast<double>(rescale_factor));
        dst[c] = (scaled - image_mean[c]) / image_std[c];
      }
    }
  }
  return x;
}

cv::Mat ChameleonImageProcessor::to_image(const FeatureMap& pixels) const {
  if (pixels.channels != 3) throw Error("image processor: decoder output has " + std::to_string(pixels.channels) + " channels");
  cv::Mat out(pixels.height, pixels.width, CV_8UC3);
  for (int y = 0; y < pixels.height; ++y) {
    cv::Vec3b* dst = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < pixels.width; ++x) {
      const float* v = pixels.pixel(y, x);
      for (int c = 0; c < 3; ++c) {
        float value = (v[c] * image_std[c] + image_mean[c]) / rescale_factor;
        value = std::isnan(value) ? 0.0f : std::clamp(value, 0.0f, 255.0f);
        dst[x][2 - c] = static_cast<std::uint8_t>(value);
      }
    }
  }
  return out;
}

}  // namespace uniwm::worldmodel
