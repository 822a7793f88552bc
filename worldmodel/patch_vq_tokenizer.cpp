#include "worldmodel/patch_vq_tokenizer.h"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "worldmodel/error.h"
#include "worldmodel/safetensors.h"

namespace uniwm::worldmodel {

namespace {
constexpr int kChannels = 3;
constexpr const char* kCodebookTensor = "codebook";
}  // namespace

PatchVqTokenizer::PatchVqTokenizer(int image_size, int patch_size, Codebook codebook)
    : image_size_(image_size), patch_size_(patch_size), grid_(0), codebook_(std::move(codebook)) {
  if (patch_size_ <= 0 || image_size_ <= 0 || image_size_ % patch_size_ != 0)
    throw Error("patch_vq: image_size " + std::to_string(image_size_) + " is not a positive multiple of patch_size " +
                std::to_string(patch_size_));
  grid_ = image_size_ / patch_size_;
  if (codebook_.rows() < 1) throw Error("patch_vq: empty codebook");
  if (codebook_.cols() != patch_size_ * patch_size_ * kChannels)
    throw Error("patch_vq: codebook vectors have " + std::to_string(codebook_.cols()) + " values, patch_size " +
                std::to_string(patch_size_) + " needs " + std::to_string(patch_size_ * patch_size_ * kChannels));
  if (!codebook_.allFinite()) throw Error("patch_vq: codebook holds NaN or Inf");
  codebook_sq_norms_ = codebook_.rowwise().squaredNorm();
}

cv::Mat PatchVqTokenizer::preprocess(const cv::Mat& image) const { return center_crop_resize(image, image_size_); }

Codebook PatchVqTokenizer::patches_of(const cv::Mat& square) const {
  const int p = patch_size_;
  Codebook out(grid_ * grid_, p * p * kChannels);
  for (int gy = 0; gy < grid_; ++gy) {
    for (int gx = 0; gx < grid_; ++gx) {
      float* row = out.row(gy * grid_ + gx).data();
      for (int y = 0; y < p; ++y) {
        const cv::Vec3b* src = square.ptr<cv::Vec3b>(gy * p + y) + gx * p;
        for (int x = 0; x < p; ++x) {
          // Stored as RGB so the codebook reads like the images people know.
          *row++ = src[x][2] / 255.0f;
          *row++ = src[x][1] / 255.0f;
          *row++ = src[x][0] / 255.0f;
        }
      }
    }
  }
  return out;
}

std::vector<int> PatchVqTokenizer::encode(const cv::Mat& image) const {
  check_bgr_image(image, "patch_vq encode");
  const Codebook patches = patches_of(preprocess(image));
  // argmin_j |x - c_j|^2 = argmin_j (|c_j|^2 - 2 x.c_j)
  Eigen::MatrixXf scores = patches * codebook_.transpose();
  std::vector<int> ids(patches.rows());
  for (Eigen::Index i = 0; i < patches.rows(); ++i) {
    Eigen::Index best;
    (codebook_sq_norms_.transpose() - 2.0f * scores.row(i)).minCoeff(&best);
    ids[i] = static_cast<int>(best);
  }
  return ids;
}

cv::Mat PatchVqTokenizer::decode(std::span<const int> ids) const {
  if (static_cast<int>(ids.size()) != tokens_per_image())
    throw Error("patch_vq decode: got " + std::to_string(ids.size()) + " codes, an image needs " +
                std::to_string(tokens_per_image()));
  const int p = patch_size_;
  cv::Mat out(image_size_, image_size_, CV_8UC3);
  for (int i = 0; i < tokens_per_image(); ++i) {
    if (ids[i] < 0 || ids[i] >= codebook_size())
      throw Error("patch_vq decode: code " + std::to_string(ids[i]) + " at position " + std::to_string(i) +
                  " outside the codebook of " + std::to_string(codebook_size()));
    const float* v = codebook_.row(ids[i]).data();
    const int gy = i / grid_, gx = i % grid_;
    for (int y = 0; y < p; ++y) {
      cv::Vec3b* dst = out.ptr<cv::Vec3b>(gy * p + y) + gx * p;
      for (int x = 0; x < p; ++x) {
        dst[x][2] = cv::saturate_cast<uchar>(*v++ * 255.0f);
        dst[x][1] = cv::saturate_cast<uchar>(*v++ * 255.0f);
        dst[x][0] = cv::saturate_cast<uchar>(*v++ * 255.0f);
      }
    }
  }
  return out;
}

PatchVqTokenizer PatchVqTokenizer::train(const std::vector<cv::Mat>& images, const PatchVqConfig& config) {
  if (images.empty()) throw Error("patch_vq train: no images");
  PatchVqTokenizer shape_only(config.image_size, config.patch_size, Codebook::Zero(1, config.patch_size * config.patch_size * kChannels));
  const int per_image = shape_only.tokens_per_image();
  const int dim = static_cast<int>(shape_only.codebook_.cols());
  cv::Mat samples(static_cast<int>(images.size()) * per_image, dim, CV_32F);
  for (std::size_t i = 0; i < images.size(); ++i) {
    check_bgr_image(images[i], "patch_vq train: image " + std::to_string(i));
    const Codebook patches = shape_only.patches_of(shape_only.preprocess(images[i]));
    std::memcpy(samples.ptr<float>(static_cast<int>(i) * per_image), patches.data(), sizeof(float) * patches.size());
  }
  if (samples.rows < config.codebook_size)
    throw Error("patch_vq train: " + std::to_string(samples.rows) + " patches are fewer than the codebook size " +
                std::to_string(config.codebook_size));
  cv::Mat labels, centers;
  // cv::kmeans draws its k-means++ seeds from the calling thread's cv::theRNG().
  const uint64 saved = cv::theRNG().state;
  cv::theRNG().state = config.seed ^ 0x9E3779B97F4A7C15ull;
  cv::kmeans(samples, config.codebook_size, labels,
             cv::TermCriteria(cv::TermCriteria::MAX_ITER + cv::TermCriteria::EPS, config.kmeans_iterations, 1e-6), 1,
             cv::KMEANS_PP_CENTERS, centers);
  cv::theRNG().state = saved;
  Codebook codebook(centers.rows, centers.cols);
  std::memcpy(codebook.data(), centers.ptr<float>(0), sizeof(float) * codebook.size());
  return PatchVqTokenizer(config.image_size, config.patch_size, std::move(codebook));
}

void PatchVqTokenizer::save(const std::filesystem::path& path) const {
  SafetensorsWriter w;
  w.set_metadata("uniwm.tokenizer", kKind);
  w.set_metadata("image_size", std::to_string(image_size_));
  w.set_metadata("patch_size", std::to_string(patch_size_));
  w.set_metadata("channel_order", "RGB");
  w.set_metadata("value_range", "0..1");
  w.add_f32(kCodebookTensor, {codebook_.rows(), codebook_.cols()}, {codebook_.data(), static_cast<std::size_t>(codebook_.size())});
  w.write(path);
}

namespace {

int metadata_int(const SafetensorsFile& file, const std::string& key) {
  auto it = file.metadata().find(key);
  if (it == file.metadata().end()) throw Error(file.path().string() + ": metadata field '" + key + "' is missing");
  try {
    std::size_t used = 0;
    const int v = std::stoi(it->second, &used);
    if (used != it->second.size()) throw std::invalid_argument("trailing characters");
    return v;
  } catch (const std::exception&) {
    throw Error(file.path().string() + ": metadata field '" + key + "' is not an integer: '" + it->second + "'");
  }
}

}  // namespace

PatchVqTokenizer PatchVqTokenizer::load(const std::filesystem::path& path) {
  SafetensorsFile file(path);
  const int image_size = metadata_int(file, "image_size");
  const int patch_size = metadata_int(file, "patch_size");
  const TensorInfo& t = file.tensor(kCodebookTensor);
  if (t.shape.size() != 2) throw Error(path.string() + ": tensor 'codebook' must be 2-D, got " + shape_to_string(t.shape));
  const auto values = file.read_f32(kCodebookTensor);
  Codebook codebook = Eigen::Map<const Codebook>(values.data(), t.shape[0], t.shape[1]);
  try {
    return PatchVqTokenizer(image_size, patch_size, std::move(codebook));
  } catch (const Error& e) {
    throw Error(path.string() + ": " + e.what());
  }
}

}  // namespace uniwm::worldmodel
