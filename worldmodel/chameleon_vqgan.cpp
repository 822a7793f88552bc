#include "worldmodel/chameleon_vqgan.h"

#include <nlohmann/json.hpp>
#include <optional>

#include "worldmodel/checkpoint.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/vqgan_blocks.h"

namespace uniwm::worldmodel {

namespace fs = std::filesystem;

namespace {

constexpr const char* kPrefix = "model.vqmodel.";

int read_positive(const nlohmann::json& j, const char* key, int fallback, const std::string& where) {
  if (!j.contains(key)) return fallback;
  if (!j.at(key).is_number_integer() || j.at(key).get<int>() <= 0)
    throw Error(where + ": field 'vq_config." + std::string(key) + "' must be a positive integer");
  return j.at(key).get<int>();
}

std::vector<int> read_ints(const nlohmann::json& j, const char* key, std::vector<int> fallback, const std::string& where) {
  if (!j.contains(key) || j.at(key).is_null()) return fallback;
  const auto& v = j.at(key);
  if (!v.is_array()) throw Error(where + ": field 'vq_config." + std::string(key) + "' must be a list of integers");
  std::vector<int> out;
  for (const auto& e : v) {
    if (!e.is_number_integer() || e.get<int>() <= 0)
      throw Error(where + ": field 'vq_config." + std::string(key) + "' must hold positive integers");
    out.push_back(e.get<int>());
  }
  return out;
}

bool in(const std::vector<int>& values, int v) { return std::find(values.begin(), values.end(), v) != values.end(); }

}  // namespace

VqganConfig VqganConfig::from_json(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) throw Error(where + ": field 'vq_config' must be an object");
  VqganConfig c;
  c.embed_dim = read_positive(j, "embed_dim", c.embed_dim, where);
  c.num_embeddings = read_positive(j, "num_embeddings", c.num_embeddings, where);
  c.latent_channels = read_positive(j, "latent_channels", c.latent_channels, where);
  c.base_channels = read_positive(j, "base_channels", c.base_channels, where);
  c.in_channels = read_positive(j, "in_channels", c.in_channels, where);
  c.out_channels = read_positive(j, "out_channels", c.out_channels, where);
  c.num_res_blocks = read_positive(j, "num_res_blocks", c.num_res_blocks, where);
  c.resolution = read_positive(j, "resolution", c.resolution, where);
  c.channel_multiplier = read_ints(j, "channel_multiplier", c.channel_multiplier, where);
  c.attn_resolutions = read_ints(j, "attn_resolutions", {}, where);
  if (j.contains("double_latent")) {
    if (!j.at("double_latent").is_boolean()) throw Error(where + ": field 'vq_config.double_latent' must be true or false");
    c.double_latent = j.at("double_latent").get<bool>();
  }
  if (j.contains("attn_type") && j.at("attn_type") != "vanilla")
    throw Error(where + ": field 'vq_config.attn_type' is " + j.at("attn_type").dump() + "; only \"vanilla\" is supported");
  if (c.double_latent) throw Error(where + ": field 'vq_config.double_latent' true is not supported (Chameleon uses false)");
  if (c.in_channels != 3 || c.out_channels != 3)
    throw Error(where + ": fields 'vq_config.in_channels' and 'out_channels' must be 3 (RGB)");
  if (c.channel_multiplier.empty()) throw Error(where + ": field 'vq_config.channel_multiplier' is empty");
  if (c.base_channels % 32 != 0) throw Error(where + ": field 'vq_config.base_channels' must be a multiple of 32 (GroupNorm groups)");
  return c;
}

nlohmann::json VqganConfig::to_json() const {
  return {{"embed_dim", embed_dim},           {"num_embeddings", num_embeddings},
          {"latent_channels", latent_channels}, {"base_channels", base_channels},
          {"in_channels", in_channels},       {"out_channels", out_channels},
          {"channel_multiplier", channel_multiplier},
          {"num_res_blocks", num_res_blocks}, {"attn_resolutions", attn_resolutions},
          {"attn_type", "vanilla"},           {"resolution", resolution},
          {"double_latent", double_latent},   {"dropout", 0.0}};
}

struct ChameleonVqgan::Network {
  struct Level {
    std::vector<ResnetBlock> blocks;
    std::vector<AttentionBlock> attention;  // after each block, at attn_resolutions
    std::optional<Conv2d> resample;         // down- or upsampling convolution
  };
  struct Coder {
    Conv2d conv_in;
    std::vector<Level> levels;  // encoder: first to last; decoder: indexed as HF's up.{i}
    ResnetBlock mid_1;
    AttentionBlock mid_attn;
    ResnetBlock mid_2;
    GroupNorm norm_out;
    Conv2d conv_out;
  };
  std::optional<Coder> encoder, decoder;
  std::optional<Conv2d> quant_conv, post_quant_conv;
};

namespace {

FeatureMap run_level(const std::vector<ResnetBlock>& blocks, const std::vector<AttentionBlock>& attention, FeatureMap x) {
  for (std::size_t b = 0; b < blocks.size(); ++b) {
    x = blocks[b].forward(x);
    if (!attention.empty()) x = attention[b].forward(x);
  }
  return x;
}

}  // namespace

ChameleonVqgan::ChameleonVqgan(const VqganConfig& config, const TensorSource& weights, ChameleonImageProcessor processor)
    : config_(config), processor_(std::move(processor)), net_(std::make_unique<Network>()) {
  const int down = config_.downsampling();
  if (processor_.crop_height % down != 0 || processor_.crop_width % down != 0)
    throw Error("chameleon_vqgan: image size " + std::to_string(processor_.crop_width) + "x" +
                std::to_string(processor_.crop_height) + " is not a multiple of the downsampling " + std::to_string(down));
  const auto& mult = config_.channel_multiplier;
  const int levels = static_cast<int>(mult.size()), base = config_.base_channels;
  const VqganWeights enc(weights, std::string(kPrefix) + "encoder.");
  const VqganWeights dec(weights, std::string(kPrefix) + "decoder.");
  const VqganWeights top(weights, kPrefix);
  auto level_name = [](const char* kind, int i) { return std::string(kind) + "." + std::to_string(i); };

  // Encoder, as HF's ChameleonVQVAEEncoder.
  {
    std::vector<Network::Level> lv(levels);
    int channels = base, res = config_.resolution;
    for (int i = 0; i < levels; ++i) {
      const int out = base * mult[i];
      for (int b = 0; b < config_.num_res_blocks; ++b) {
        const std::string name = level_name("down", i) + ".block." + std::to_string(b);
        lv[i].blocks.push_back(enc.resnet_block(name, channels, out));
        channels = out;
        if (in(config_.attn_resolutions, res))
          lv[i].attention.push_back(enc.attention_block(level_name("down", i) + ".attn." + std::to_string(b), channels));
      }
      if (i != levels - 1) {
        lv[i].resample = enc.conv(level_name("down", i) + ".downsample.conv", {channels, channels, 3, 2, 0, 0, 1, 1});
        res /= 2;
      }
    }
    net_->encoder = Network::Coder{enc.conv("conv_in", ConvGeometry::same(config_.in_channels, base, 3)),
                                   std::move(lv),
                                   enc.resnet_block("mid.block_1", channels, channels),
                                   enc.attention_block("mid.attn_1", channels),
                                   enc.resnet_block("mid.block_2", channels, channels),
                                   enc.group_norm("norm_out", channels),
                                   enc.conv("conv_out", ConvGeometry::same(channels, config_.latent_channels, 3))};
  }
  net_->quant_conv = top.conv("quant_conv", ConvGeometry::same(config_.latent_channels, config_.embed_dim, 1));
  net_->post_quant_conv = top.conv("post_quant_conv", ConvGeometry::same(config_.embed_dim, config_.latent_channels, 1));

  // Decoder, as ChameleonVQVAEDecoder: levels built from the last to the first.
  {
    std::vector<Network::Level> lv(levels);
    int channels = base * mult[levels - 1], res = config_.resolution / down;
    const int top_channels = channels;
    for (int i = levels - 1; i >= 0; --i) {
      const int out = base * mult[i];
      for (int b = 0; b < config_.num_res_blocks + 1; ++b) {
        lv[i].blocks.push_back(dec.resnet_block(level_name("up", i) + ".block." + std::to_string(b), channels, out));
        channels = out;
        if (in(config_.attn_resolutions, res))
          lv[i].attention.push_back(dec.attention_block(level_name("up", i) + ".attn." + std::to_string(b), channels));
      }
      if (i != 0) {
        lv[i].resample = dec.conv(level_name("up", i) + ".upsample.conv", ConvGeometry::same(channels, channels, 3));
        res *= 2;
      }
    }
    net_->decoder = Network::Coder{dec.conv("conv_in", ConvGeometry::same(config_.latent_channels, top_channels, 3)),
                                   std::move(lv),
                                   dec.resnet_block("mid.block_1", top_channels, top_channels),
                                   dec.attention_block("mid.attn_1", top_channels),
                                   dec.resnet_block("mid.block_2", top_channels, top_channels),
                                   dec.group_norm("norm_out", channels),
                                   dec.conv("conv_out", ConvGeometry::same(channels, config_.out_channels, 3))};
  }

  const auto embedding = top.read("quantize.embedding.weight", {config_.num_embeddings, config_.embed_dim});
  codebook_ = Eigen::Map<const Codebook>(embedding.data(), config_.num_embeddings, config_.embed_dim);
  codebook_sq_norms_ = codebook_.rowwise().squaredNorm();
}

ChameleonVqgan::~ChameleonVqgan() = default;

std::unique_ptr<ChameleonVqgan> ChameleonVqgan::load(const fs::path& dir, int image_size) {
  const fs::path config_path = dir / "config.json";
  const nlohmann::json config = read_json_file(config_path, "model config");
  if (!config.is_object() || !config.contains("vq_config"))
    throw Error(config_path.string() + ": field 'vq_config' is missing (not a Chameleon/Anole folder)");
  const VqganConfig vq = VqganConfig::from_json(config.at("vq_config"), config_path.string());
  ChameleonImageProcessor processor = ChameleonImageProcessor::load(dir);
  if (image_size > 0) processor.set_size(image_size);
  const Checkpoint checkpoint(dir);
  return std::make_unique<ChameleonVqgan>(vq, checkpoint, std::move(processor));
}

FeatureMap ChameleonVqgan::encode_latent(const FeatureMap& pixels) const {
  const Network::Coder& e = *net_->encoder;
  FeatureMap x = e.conv_in.forward(pixels);
  for (const auto& level : e.levels) {
    x = run_level(level.blocks, level.attention, std::move(x));
    if (level.resample) x = level.resample->forward(x);
  }
  x = e.mid_2.forward(e.mid_attn.forward(e.mid_1.forward(x)));
  x = e.conv_out.forward(e.norm_out.forward(x, true));
  return net_->quant_conv->forward(x);
}

std::vector<int> ChameleonVqgan::quantize(const FeatureMap& latent) const {
  if (latent.channels != config_.embed_dim)
    throw Error("chameleon_vqgan quantize: latent has " + std::to_string(latent.channels) + " channels, the codebook " +
                std::to_string(config_.embed_dim));
  const Eigen::Index n = static_cast<Eigen::Index>(latent.pixels());
  const Eigen::Map<const Codebook> z(latent.data.data(), n, config_.embed_dim);
  // argmin_j |z - e_j|^2 = argmin_j (|e_j|^2 - 2 z.e_j)
  const Eigen::MatrixXf scores = z * codebook_.transpose();
  std::vector<int> ids(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    Eigen::Index best;
    (codebook_sq_norms_.transpose() - 2.0f * scores.row(i)).minCoeff(&best);
    ids[i] = static_cast<int>(best);
  }
  return ids;
}

FeatureMap ChameleonVqgan::decode_pixels(std::span<const int> ids) const {
  if (static_cast<int>(ids.size()) != tokens_per_image())
    throw Error("chameleon_vqgan decode: got " + std::to_string(ids.size()) + " codes, an image of " +
                std::to_string(image_size()) + " px needs " + std::to_string(tokens_per_image()));
  FeatureMap z(grid_height(), grid_width(), config_.embed_dim);
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (ids[i] < 0 || ids[i] >= config_.num_embeddings)
      throw Error("chameleon_vqgan decode: code " + std::to_string(ids[i]) + " at position " + std::to_string(i) +
                  " outside the codebook of " + std::to_string(config_.num_embeddings));
    std::copy_n(codebook_.row(ids[i]).data(), config_.embed_dim, z.data.data() + i * config_.embed_dim);
  }
  const Network::Coder& d = *net_->decoder;
  FeatureMap x = d.conv_in.forward(net_->post_quant_conv->forward(z));
  x = d.mid_2.forward(d.mid_attn.forward(d.mid_1.forward(x)));
  for (int i = static_cast<int>(d.levels.size()) - 1; i >= 0; --i) {
    x = run_level(d.levels[i].blocks, d.levels[i].attention, std::move(x));
    if (d.levels[i].resample) x = d.levels[i].resample->forward(upsample_nearest_2x(x));
  }
  return d.conv_out.forward(d.norm_out.forward(x, true));
}

std::vector<int> ChameleonVqgan::encode(const cv::Mat& image) const {
  return quantize(encode_latent(processor_.normalize(preprocess(image))));
}

cv::Mat ChameleonVqgan::decode(std::span<const int> ids) const { return processor_.to_image(decode_pixels(ids)); }

bool is_chameleon_folder(const fs::path& dir) {
  if (!fs::is_directory(dir) || !fs::exists(dir / "config.json")) return false;
  try {
    const auto j = read_json_file(dir / "config.json", "model config");
    return j.is_object() && j.contains("vq_config");
  } catch (const Error&) {
    return false;
  }
}

}  // namespace uniwm::worldmodel
