#pragma once
// The Chameleon VQGAN image tokenizer (Make-a-Scene's VQ-VAE as Chameleon and Anole ship it):
// encoder, nearest-codebook quantizer and decoder, read from a Hugging Face Chameleon/Anole
// folder (config.json's vq_config, weights under model.vqmodel.*, preprocessor_config.json),
// weights widened to F32 at load and convolutions computed by oneDNN.
#include <filesystem>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <span>
#include <string>
#include <vector>

#include "worldmodel/chameleon_image_processor.h"
#include "worldmodel/feature_map.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::worldmodel {

class TensorSource;

// Hugging Face's ChameleonVQVAEConfig fields that shape the network.
struct VqganConfig {
  int embed_dim = 256;
  int num_embeddings = 8192;
  int latent_channels = 256;
  int base_channels = 128;
  int in_channels = 3;
  int out_channels = 3;
  std::vector<int> channel_multiplier{1, 1, 2, 2, 4};
  int num_res_blocks = 2;
  std::vector<int> attn_resolutions;  // resolutions with attention in the levels (none in Chameleon)
  int resolution = 512;
  bool double_latent = false;

  // vq_config of config.json; fields this network does not use are ignored, the ones it uses
  // are checked. `where` names the file.
  static VqganConfig from_json(const nlohmann::json& vq_config, const std::string& where);
  nlohmann::json to_json() const;
  int downsampling() const { return 1 << (static_cast<int>(channel_multiplier.size()) - 1); }
};

class ChameleonVqgan final : public ImageTokenizer {
 public:
  static constexpr const char* kKind = "chameleon_vqgan";

  // image_size 0: the folder's preprocessor crop size (512 for Anole; UniWM uses 448).
  static std::unique_ptr<ChameleonVqgan> load(const std::filesystem::path& dir, int image_size = 0);
  // From an open checkpoint or random weights (the weights are copied; the source may go).
  ChameleonVqgan(const VqganConfig& config, const TensorSource& weights, ChameleonImageProcessor processor);
  ~ChameleonVqgan() override;

  std::string kind() const override { return kKind; }
  int image_size() const override { return processor_.crop_height; }
  int tokens_per_image() const override { return grid_height() * grid_width(); }
  int codebook_size() const override { return config_.num_embeddings; }
  const Codebook& codebook() const override { return codebook_; }

  std::vector<int> encode(const cv::Mat& image) const override;
  cv::Mat decode(std::span<const int> ids) const override;
  cv::Mat preprocess(const cv::Mat& image) const override { return processor_.resize_and_crop(image); }

  // The steps one by one, for tests and benchmarks: normalised pixels -> quant_conv output;
  // latent -> nearest codes (raster order); codes -> decoder pixels (before post-processing).
  FeatureMap encode_latent(const FeatureMap& pixels) const;
  std::vector<int> quantize(const FeatureMap& latent) const;
  FeatureMap decode_pixels(std::span<const int> ids) const;

  const VqganConfig& config() const { return config_; }
  const ChameleonImageProcessor& processor() const { return processor_; }
  int grid_height() const { return processor_.crop_height / config_.downsampling(); }
  int grid_width() const { return processor_.crop_width / config_.downsampling(); }

 private:
  struct Network;
  VqganConfig config_;
  ChameleonImageProcessor processor_;
  Codebook codebook_;
  Eigen::VectorXf codebook_sq_norms_;
  std::unique_ptr<Network> net_;
};

// True when `dir` holds a Hugging Face Chameleon/Anole config.json with a vq_config.
bool is_chameleon_folder(const std::filesystem::path& dir);

}  // namespace uniwm::worldmodel
