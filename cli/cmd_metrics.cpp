// uniwm metrics image A.png B.png: SSIM and PSNR of two images of equal size.
#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "planner/metrics.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::cli {

void add_metrics_commands(CLI::App& app, Action& run) {
  auto* group = app.add_subcommand("metrics", "Metrics: image (SSIM, PSNR)");
  group->require_subcommand(1);
  auto* cmd = group->add_subcommand("image", "Print {\"ssim\": ..., \"psnr\": ...} for two images of equal size");
  auto a = std::make_shared<std::string>(), b = std::make_shared<std::string>();
  cmd->add_option("a", *a, "first image")->required();
  cmd->add_option("b", *b, "second image")->required();
  cmd->callback([&run, a, b] {
    run = [a, b] {
      const cv::Mat ia = worldmodel::read_image(*a), ib = worldmodel::read_image(*b);
      const double p = planner::psnr(ia, ib);
      nlohmann::json j = {{"ssim", planner::ssim(ia, ib)}};
      // JSON has no infinity: identical images report psnr null and identical true.
      j["psnr"] = std::isinf(p) ? nlohmann::json(nullptr) : nlohmann::json(p);
      if (std::isinf(p)) j["identical"] = true;
      std::cout << j.dump() << "\n";
    };
  });
}

}  // namespace uniwm::cli
