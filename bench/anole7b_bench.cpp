// An Anole-7B-shaped random folder (32 layers, hidden 4096, vocabulary 65536 + 1554 bin
// tokens, BF16, Chameleon's VQGAN; made to open its image at once in the visualisation substep,
// AnoleLayoutOptions::opens_images) written in Anole's layout, loaded (mapped or resident), and run: the
// prefill of an action prompt's length and 8 decoded tokens, or (--step, --steps N) whole UniWM
// steps as the rollout runs them on an official model: the memory extraction of the action
// prompt, the action's generation (up to 128 tokens of free text), the visualisation prompt
// and its 784 generated image codes, generated as the official code does (interleaved text and
// image), with the episode's prompt prefixes reused (--no-reuse: recomputed). Reports the
// seconds of each part, the prompt tokens it reused and the peak resident memory (getrusage),
// the figures of docs/PERFORMANCE.md.
//
// usage: anole7b_bench DIR [PREFILL_TOKENS=2400] [THREADS=2] [--step | --steps N] [--no-reuse] [--matmul f32|bf16] [--resident]
// (--matmul: what the mapped BF16 matrices compute prompts in; f32, the reference, by default;
// --resident: the weights copied into huge pages, WeightStorage::Resident, instead of mapped)
// DIR is written when it has no config.json (about 14.6 GB; reused by later runs).
#include <sys/resource.h>

#include <chrono>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>

#include "planner/action_prompt.h"
#include "planner/local_components.h"
#include "planner/model_bundle.h"
#include "planner/rollout.h"
#include "worldmodel/anole_layout.h"
#include "worldmodel/transformer.h"

namespace uw = uniwm::worldmodel;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double peak_rss_gib() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0 / 1024.0;  // ru_maxrss is in KiB on Linux
}

// Major page faults so far: weights the kernel had evicted from the page cache and read again.
long major_faults() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_majflt;
}

// An episode's UniWM steps as planner::rollout makes their backbone calls with memory
// intra+cross on an official model, the episode's prompt prefixes reused across steps and
// substeps unless `reuse` is off. A random model writes no parseable action, so the image
// substep is given a fixed move; the action's generation still runs (its free text, up to 128
// tokens). Each step's current view is the view the step before imagined.
int time_uniwm_steps(const std::filesystem::path& dir, uw::MatmulPrecision matmul, int steps, bool reuse, bool resident) {
  namespace up = uniwm::planner;
  auto t0 = std::chrono::steady_clock::now();
  up::ModelLoadOptions options;
  options.matmul = matmul;
  options.resident_weights = resident;
  const up::ModelBundle bundle = up::ModelBundle::load(dir, options);
  std::cout << "bundle loaded (" << (resident ? "resident" : "mapped") << ") in " << seconds_since(t0) << " s; peak RSS " << peak_rss_gib() << " GiB\n";
  up::LocalBackbone backbone(bundle);
  backbone.use_prefix_handle(reuse ? 1 : uw::kNoPrefixHandle);
  up::LocalMemoryStore store(bundle.memory);
  store.reset(1);
  const up::RolloutContext ctx{bundle.vocab, bundle.text, bundle.prompt_template, bundle.images.get(), bundle.world_anchor};
  const int codes = bundle.images->tokens_per_image();
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> code(0, bundle.images->codebook_size() - 1);
  std::vector<int> start(codes), goal(codes);
  for (int& c : start) c = code(rng);
  for (int& c : goal) c = code(rng);
  std::vector<int> current = start;
  double episode = 0;
  for (int t = 0; t < steps; ++t) {
    uw::PromptInputs in;
    in.start = start;
    in.goal = goal;
    in.current = current;
    in.start_pose = {0.0, 0.0, 0.0};
    in.dataset = "go_stanford";
    const uw::Prompt ap = up::action_prompt(bundle.vocab, bundle.text, bundle.prompt_template, in);
    double total = 0;
    auto part = [&](const std::string& what, auto&& f) {
      const auto t1 = std::chrono::steady_clock::now();
      f();
      const double s = seconds_since(t1);
      total += s;
      std::cout << "step " << t + 1 << ": " << what << ": " << s << " s (" << backbone.last_reused_tokens() << " prompt tokens reused); peak RSS "
                << peak_rss_gib() << " GiB; major faults " << major_faults() << std::endl;
    };
    uniwm::memory::IntraStepMemory intra;
    intra.step = t;
    part("extract the current view's K/V (prefill of the " + std::to_string(ap.tokens.size()) + "-token action prompt)",
         [&] { intra.layers = backbone.extract(ap.tokens, ap.current_span, bundle.memory.layers, bundle.memory.published_quirks); });
    uw::AttentionMemory fused = store.fuse(1, intra);
    fused.query_begin = ap.current_span.offset;
    fused.query_end = ap.current_span.offset + ap.current_span.size;
    fused.replace_queries = bundle.memory.replace_queries;
    std::vector<int> action;
    part("generate the action (prefill with memory + free text)", [&] { action = backbone.generate(ap.tokens, up::Role::Action, bundle.decoding, &fused); });
    std::cout << "  the action's tokens: " << action.size() << "\n";
    const std::vector<double> move = {0.5, 0.0, 0.1};
    const std::vector<uw::ActionBin> bins = bundle.vocab.actions().encode(move);
    const uw::Prompt ip = up::image_prompt(ctx, bundle.step_strategy, in, bins);
    uw::AttentionMemory image_memory = fused;
    image_memory.query_begin = ip.current_span.offset;
    image_memory.query_end = ip.current_span.offset + ip.current_span.size;
    std::vector<int> image;
    part("imagine the next view (prefill of the " + std::to_string(ip.tokens.size()) + "-token visualisation prompt + " +
             std::to_string(codes) + " codes)",
         [&] { image = backbone.generate(ip.tokens, up::Role::Image, bundle.image_decoding.value_or(bundle.decoding), &image_memory); });
    const auto view = up::read_view(bundle.vocab, image, codes);
    std::cout << "  the image substep's tokens: " << image.size() << (view ? ", a view of " + std::to_string(view->size()) + " codes" : ", no view")
              << "\n";
    store.append(1, intra);
    if (view) current = bundle.images->reencode(*view);
    episode += total;
    std::cout << "UniWM step " << t + 1 << ": " << total << " s; peak RSS " << peak_rss_gib() << " GiB" << std::endl;
  }
  std::cout << steps << " step(s), prefix reuse " << (reuse ? "on" : "off") << ": " << episode << " s; peak RSS " << peak_rss_gib() << " GiB\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: anole7b_bench DIR [PREFILL_TOKENS] [THREADS] [--step] [--steps N] [--no-reuse] [--matmul f32|bf16] [--resident]\n";
    return 2;
  }
  const std::filesystem::path dir = argv[1];
  const int prefill = argc > 2 ? std::stoi(argv[2]) : 2400;
  const int threads = argc > 3 ? std::stoi(argv[3]) : 2;
  bool step = false, reuse = true, resident = false;
  int steps = 1;
  uw::MatmulPrecision matmul = uw::MatmulPrecision::F32;
  for (int i = 4; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--step") step = true;
    else if (a == "--steps" && i + 1 < argc) step = true, steps = std::stoi(argv[++i]);
    else if (a == "--no-reuse") reuse = false;
    else if (a == "--resident") resident = true;
    else if (a == "--matmul" && i + 1 < argc) matmul = uw::parse_matmul_precision(argv[++i], "--matmul");
    else {
      std::cerr << "anole7b_bench: unknown argument " << a << "\n";
      return 2;
    }
  }
  std::cout << "matmul precision " << uw::to_string(matmul) << ", " << threads << " thread(s)\n";
  uw::set_num_threads(threads);
  if (!std::filesystem::exists(dir / "config.json")) {
    const nlohmann::json config = {{"vocab_size", 65536}, {"hidden_size", 4096}, {"intermediate_size", 11008},
                                   {"num_hidden_layers", 32},     {"num_attention_heads", 32}, {"num_key_value_heads", 32},
                                   {"max_position_embeddings", 4096}, {"rope_theta", 10000.0}, {"rms_norm_eps", 1e-5}};
    uw::AnoleLayoutOptions options;
    options.seed = 1;
    options.image_size = 448;
    options.bin_tokens = true;  // an official UniWM model's folder: the vocabulary grows to 65536 + 1554
    options.opens_images = true;
    const auto t0 = std::chrono::steady_clock::now();
    uw::write_anole_folder(dir, config, options);
    std::cout << "wrote " << dir << " in " << seconds_since(t0) << " s\n";
  }
  if (step) return time_uniwm_steps(dir, matmul, steps, reuse, resident);
  auto t0 = std::chrono::steady_clock::now();
  uw::Model model = uw::Model::load(dir, resident ? uw::WeightStorage::Resident : uw::WeightStorage::Mapped);
  model.set_matmul_precision(matmul);
  std::cout << "loaded " << (resident ? "resident" : "mapped") << " in " << seconds_since(t0) << " s; peak RSS " << peak_rss_gib() << " GiB\n";
  const uw::Transformer tf(model);
  const int decoded = 8;
  uw::KvCache cache(model.config(), prefill + decoded);
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> id(0, model.config().vocab_size - 1);
  std::vector<int> tokens(prefill);
  for (auto& t : tokens) t = id(rng);
  t0 = std::chrono::steady_clock::now();
  tf.forward(tokens, cache, nullptr, true);
  const double prefill_s = seconds_since(t0);
  const double params = 32.0 * (4 * 4096.0 * 4096 + 3 * 4096.0 * 11008);
  std::cout << "prefill " << prefill << " tokens: " << prefill_s << " s (" << 2.0 * params * prefill / prefill_s / 1e9
            << " GFLOP/s in the layer matmuls); peak RSS " << peak_rss_gib() << " GiB\n";
  double total = 0, best = 1e30;
  for (int i = 0; i < decoded; ++i) {
    t0 = std::chrono::steady_clock::now();
    tf.forward(std::vector<int>{id(rng)}, cache, nullptr, true);
    const double s = seconds_since(t0);
    total += s, best = std::min(best, s);
  }
  std::cout << decoded << " decoded tokens after " << prefill << ": mean " << total / decoded << " s, best " << best << " s; peak RSS "
            << peak_rss_gib() << " GiB; major faults " << major_faults() << " (threads " << threads << ")\n";
  return 0;
}
