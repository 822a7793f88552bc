// uniwm tokenizer {train, encode, decode, eval}: the VQ image tokenizer.
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli/commands.h"
#include "cli/io_util.h"
#include "worldmodel/chameleon_image_processor.h"
#include "worldmodel/chameleon_vocabulary_map.h"
#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/error.h"
#include "worldmodel/patch_vq_tokenizer.h"

namespace uniwm::cli {
namespace fs = std::filesystem;

namespace {

std::vector<fs::path> list_images(const std::vector<std::string>& roots) {
  std::vector<fs::path> out;
  for (const auto& root : roots) {
    if (!fs::exists(root)) throw UsageError("--images: no such file or folder: " + root);
    if (fs::is_regular_file(root)) {
      out.emplace_back(root);
      continue;
    }
    std::vector<fs::path> found;
    for (const auto& e : fs::recursive_directory_iterator(root, fs::directory_options::follow_directory_symlink)) {
      if (!e.is_regular_file()) continue;
      std::string ext = e.path().extension().string();
      std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
      if (ext == ".jpg" || ext == ".jpeg" || ext == ".png") found.push_back(e.path());
    }
    std::sort(found.begin(), found.end());
    if (found.empty()) throw UsageError("--images: no .jpg/.jpeg/.png files under " + root);
    out.insert(out.end(), found.begin(), found.end());
  }
  return out;
}

struct CodecOptions {
  std::string tokenizer;
  int image_size = 0;
  bool ids = false;
};

void add_codec_options(CLI::App& cmd, CodecOptions& o) {
  cmd.add_option("--tokenizer", o.tokenizer, "tokenizer .safetensors, or a Chameleon/Anole model folder")->required();
  cmd.add_option("--image-size", o.image_size, "VQGAN processor size (default: the folder's preprocessor_config.json)");
  cmd.add_flag("--ids", o.ids, "the model's vocabulary ids instead of VQ codes (a model folder's vocabulary_map)");
}

worldmodel::ChameleonVocabularyMap vocabulary_map_for(const CodecOptions& o, const worldmodel::ImageTokenizer& tok) {
  if (!fs::is_directory(o.tokenizer))
    throw UsageError("--ids needs a model folder with a vocabulary_map in its config.json; " + o.tokenizer + " is a file");
  return worldmodel::ChameleonVocabularyMap::load(o.tokenizer, tok.codebook_size());
}

}  // namespace

void add_tokenizer_commands(CLI::App& app, Action& run) {
  auto* group = app.add_subcommand("tokenizer", "VQ image tokenizer: train, encode, decode, eval");
  group->require_subcommand(1);

  {
    auto* cmd = group->add_subcommand("train", "Learn a patch codebook by k-means++ from images");
    struct Opts {
      std::vector<std::string> images;
      std::string out;
      worldmodel::PatchVqConfig cfg;
    };
    auto o = std::make_shared<Opts>();
    cmd->add_option("--images", o->images, "image files or folders (searched recursively)")->required();
    cmd->add_option("--out", o->out, "output .safetensors")->required();
    cmd->add_option("--size", o->cfg.image_size, "square image size")->capture_default_str();
    cmd->add_option("--patch", o->cfg.patch_size, "patch size")->capture_default_str();
    cmd->add_option("--codes", o->cfg.codebook_size, "codebook size K")->capture_default_str();
    cmd->add_option("--iterations", o->cfg.kmeans_iterations, "k-means iterations")->capture_default_str();
    cmd->add_option("--seed", o->cfg.seed, "random seed")->capture_default_str();
    cmd->callback([&run, o] {
      run = [o] {
        std::vector<cv::Mat> images;
        for (const auto& p : list_images(o->images)) images.push_back(worldmodel::read_image(p));
        std::cerr << "training a " << o->cfg.codebook_size << "-code tokenizer on " << images.size() << " images\n";
        const auto tok = worldmodel::PatchVqTokenizer::train(images, o->cfg);
        tok.save(o->out);
        std::cerr << "wrote " << o->out << "\n";
      };
    });
  }
  {
    auto* cmd = group->add_subcommand("encode", "Print the image's codes (or, with --ids, their vocabulary ids), comma-separated");
    auto o = std::make_shared<CodecOptions>();
    auto image = std::make_shared<std::string>();
    add_codec_options(*cmd, *o);
    cmd->add_option("image", *image, "image file")->required();
    cmd->callback([&run, o, image] {
      run = [o, image] {
        const auto tok = worldmodel::load_image_tokenizer(o->tokenizer, o->image_size);
        const bool vqgan = tok->kind() == worldmodel::ChameleonVqgan::kKind;
        // The VQGAN takes what HF's processor takes (alpha, grey); the patch codebook colour only.
        const cv::Mat img = vqgan ? worldmodel::read_image_any(*image) : worldmodel::read_image(*image);
        auto codes = tok->encode(img);
        if (o->ids) {
          const auto map = vocabulary_map_for(*o, *tok);
          for (int& c : codes) c = map.image_id(c);
        }
        std::cout << join_ids(codes) << "\n";
      };
    });
  }
  {
    auto* cmd = group->add_subcommand("decode", "Read codes (or, with --ids, vocabulary ids) from stdin and write the image");
    auto o = std::make_shared<CodecOptions>();
    auto out = std::make_shared<std::string>();
    add_codec_options(*cmd, *o);
    cmd->add_option("--out", *out, "output image (.png)")->required();
    cmd->callback([&run, o, out] {
      run = [o, out] {
        const auto tok = worldmodel::load_image_tokenizer(o->tokenizer, o->image_size);
        auto codes = parse_ids(read_all(std::cin), "stdin");
        if (o->ids) {
          const auto map = vocabulary_map_for(*o, *tok);
          for (std::size_t i = 0; i < codes.size(); ++i) {
            if (!map.is_image_id(codes[i]))
              throw Error("stdin: id " + std::to_string(codes[i]) + " at position " + std::to_string(i) + " is not an image token");
            codes[i] = map.image_code(codes[i]);
          }
        }
        const cv::Mat image = tok->decode(codes);
        if (!cv::imwrite(*out, image)) throw Error(*out + ": cannot write image");
      };
    });
  }
  {
    auto* cmd = group->add_subcommand("eval", "Reconstruction PSNR of the tokenizer on images (JSON)");
    auto tok_path = std::make_shared<std::string>();
    auto images = std::make_shared<std::vector<std::string>>();
    cmd->add_option("--tokenizer", *tok_path, "tokenizer .safetensors, or a Chameleon/Anole model folder")->required();
    cmd->add_option("--images", *images, "image files or folders")->required();
    cmd->callback([&run, tok_path, images] {
      run = [tok_path, images] {
        const auto tok = worldmodel::load_image_tokenizer(*tok_path);
        double sum = 0.0;
        const auto paths = list_images(*images);
        for (const auto& p : paths) {
          const cv::Mat image = worldmodel::read_image(p);
          const cv::Mat rec = tok->decode(tok->encode(image));
          sum += cv::PSNR(tok->preprocess(image), rec, 255.0);
        }
        nlohmann::json j = {{"images", paths.size()}, {"psnr_mean", sum / paths.size()}, {"image_size", tok->image_size()},
                            {"tokens_per_image", tok->tokens_per_image()}, {"codebook_size", tok->codebook_size()}};
        std::cout << j.dump() << "\n";
      };
    });
  }
}

}  // namespace uniwm::cli
