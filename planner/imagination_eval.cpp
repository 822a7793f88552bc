#include "planner/imagination_eval.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <span>

#include "planner/episode_map.h"
#include "planner/imagined_views.h"
#include "planner/metrics.h"
#include "planner/rollout.h"

namespace uniwm::planner {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace worldmodel;

namespace {
// Share of positions where two views hold the same code.
double agreement(std::span<const int> a, std::span<const int> b) {
  int same = 0;
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i) same += a[i] == b[i];
  return a.empty() ? 0.0 : static_cast<double>(same) / static_cast<double>(a.size());
}
double distinct(std::span<const int> codes) { return static_cast<double>(std::set<int>(codes.begin(), codes.end()).size()); }
}  // namespace

// One-step and @5 imagination under ground-truth actions, and the tokenizer's upper bound.
json imagination(const ModelBundle& m, const ImageTokenizer& images, Backbone& backbone, CodeCache& codes, const std::vector<dataset::Episode>& eps,
                 int max_episodes, const fs::path& strip_png) {
  std::vector<cv::Mat> strip_real, strip_one, strip_open;
  double s1 = 0, p1 = 0, s5 = 0, p5 = 0, st = 0, pt = 0;
  // Codes: the one-step view's agreement with the real next view's, that of copying the current
  // view (the no-change predictor), and how many distinct codes a view holds.
  double agree1 = 0, agree_copy = 0, distinct1 = 0, distinct_real = 0;
  double copy_ssim = 0;  // the current view's reconstruction against the real next view: what imagining must beat
  int n1 = 0, n5 = 0, failed = 0;
  // The official GT-action rollout re-reads the start, the goal and each view it feeds back
  // (_sanitize_generated_image), and gives up a trajectory whose step imagines no view.
  const RolloutContext ctx{m.vocab, m.text, m.prompt_template, &images, m.world_anchor};
  auto reread = [&](std::vector<int> view, int times) { return reread_view(ctx, std::move(view), times); };
  for (int e = 0; e < std::min<int>(max_episodes, static_cast<int>(eps.size())); ++e) {
    const auto& ep = eps[e];
    const std::vector<int> start = reread(codes.codes(ep.frames[0]), 1), goal = reread(codes.codes(ep.frames[ep.steps()]), 1);
    std::vector<int> current = start;
    for (int t = 0; t < ep.steps() && t < 5; ++t) {
      PromptInputs pin = prompt_inputs(codes, ep, 0, ep.steps(), t);
      pin.start = start;
      pin.goal = goal;
      const std::vector<int> gt_current = reread(codes.codes(ep.frames[t]), 1);
      const auto bins = m.vocab.actions().encode(std::vector<double>(ep.actions[t].data(), ep.actions[t].data() + 3));
      auto imagine = [&](std::span<const int> cur) {
        pin.current = cur;
        return imagine_view(m, ctx, backbone, pin, bins);
      };
      const cv::Mat truth = images.preprocess(read_image(ep.frames[t + 1]));
      const auto one_step = imagine(gt_current);
      auto fed_back = imagine(current);  // open loop: feed back the imagination
      if (!one_step || !fed_back) {
        ++failed;
        break;
      }
      const std::vector<int>& next_codes = codes.codes(ep.frames[t + 1]);
      agree1 += agreement(*one_step, next_codes);
      agree_copy += agreement(gt_current, next_codes);
      distinct1 += distinct(*one_step);
      distinct_real += distinct(next_codes);
      const cv::Mat one = images.decode(*one_step);
      s1 += ssim(one, truth);
      p1 += std::min(psnr(one, truth), 100.0);
      const cv::Mat rec = images.decode(codes.codes(ep.frames[t + 1]));
      st += ssim(rec, truth);
      copy_ssim += ssim(images.decode(gt_current), truth);
      pt += std::min(psnr(rec, truth), 100.0);
      ++n1;
      current = reread(*fed_back, 2);
      if (e == 0) {
        strip_real.push_back(truth);
        strip_one.push_back(one);
        strip_open.push_back(images.decode(*fed_back));
      }
      if (t == 4) {
        const cv::Mat five = images.decode(*fed_back);
        s5 += ssim(five, truth);
        p5 += std::min(psnr(five, truth), 100.0);
        ++n5;
      }
    }
  }
  if (!strip_real.empty())
    cv::imwrite(strip_png.string(), view_strip({{"real", strip_real}, {"one step", strip_one}, {"open loop", strip_open}}, 128));
  json j = {{"frames", n1}, {"ssim_1", n1 ? s1 / n1 : 0}, {"psnr_1", n1 ? p1 / n1 : 0},
            {"tokenizer_ssim", n1 ? st / n1 : 0}, {"tokenizer_psnr", n1 ? pt / n1 : 0}, {"episodes_at_5", n5},
            {"episodes_without_view", failed}, {"code_agreement_1", n1 ? agree1 / n1 : 0},
            {"copy_current_code_agreement", n1 ? agree_copy / n1 : 0}, {"copy_current_ssim", n1 ? copy_ssim / n1 : 0}, {"distinct_codes_1", n1 ? distinct1 / n1 : 0},
            {"distinct_codes_real", n1 ? distinct_real / n1 : 0}};
  if (n5) j["ssim_5"] = s5 / n5, j["psnr_5"] = p5 / n5;
  return j;
}

}  // namespace uniwm::planner
