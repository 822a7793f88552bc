// uniwm tokenizer {train, encode, decode, eval}: the VQ image tokenizer.
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli/commands.h"
#include "cli/io_util.h"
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
    auto* cmd = group->add_subcommand("encode", "Print the image's codes, comma-separated");
    auto tok_path = std::make_shared<std::string>();
    auto image = std::make_shared<std::string>();
    cmd->add_option("--tokenizer", *tok_path, "tokenizer .safetensors")->required();
    cmd->add_option("image", *image, "image file")->required();
    cmd->callback([&run, tok_path, image] {
      run = [tok_path, image] {
        const auto tok = worldmodel::load_image_tokenizer(*tok_path);
        std::cout << join_ids(tok->encode(worldmodel::read_image(*image))) << "\n";
      };
    });
  }
  {
    auto* cmd = group->add_subcommand("decode", "Read codes from stdin and write the image");
    auto tok_path = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    cmd->add_option("--tokenizer", *tok_path, "tokenizer .safetensors")->required();
    cmd->add_option("--out", *out, "output image (.png)")->required();
    cmd->callback([&run, tok_path, out] {
      run = [tok_path, out] {
        const auto tok = worldmodel::load_image_tokenizer(*tok_path);
        const auto ids = parse_ids(read_all(std::cin), "stdin");
        const cv::Mat image = tok->decode(ids);
        if (!cv::imwrite(*out, image)) throw Error(*out + ": cannot write image");
      };
    });
  }
  {
    auto* cmd = group->add_subcommand("eval", "Reconstruction PSNR of the tokenizer on images (JSON)");
    auto tok_path = std::make_shared<std::string>();
    auto images = std::make_shared<std::vector<std::string>>();
    cmd->add_option("--tokenizer", *tok_path, "tokenizer .safetensors")->required();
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
