// An Anole-7B-shaped random folder (32 layers, hidden 4096, vocabulary 65536 + 1554 bin
// tokens, BF16, Chameleon's VQGAN) written in Anole's layout, loaded mapped, and run: the
// prefill of an action prompt's length and one decoded token. Reports the seconds of each
// part and the peak resident memory (getrusage), the figures of docs/PERFORMANCE.md.
//
// usage: anole7b_bench DIR [PREFILL_TOKENS=2400] [THREADS=2]
// DIR is written when it has no config.json (about 14.6 GB; reused by later runs).
#include <sys/resource.h>

#include <chrono>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>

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

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: anole7b_bench DIR [PREFILL_TOKENS] [THREADS]\n";
    return 2;
  }
  const std::filesystem::path dir = argv[1];
  const int prefill = argc > 2 ? std::stoi(argv[2]) : 2400;
  const int threads = argc > 3 ? std::stoi(argv[3]) : 2;
  uw::set_num_threads(threads);
  if (!std::filesystem::exists(dir / "config.json")) {
    const nlohmann::json config = {{"vocab_size", 65536 + 1554}, {"hidden_size", 4096}, {"intermediate_size", 11008},
                                   {"num_hidden_layers", 32},     {"num_attention_heads", 32}, {"num_key_value_heads", 32},
                                   {"max_position_embeddings", 4096}, {"rope_theta", 10000.0}, {"rms_norm_eps", 1e-5}};
    uw::AnoleLayoutOptions options;
    options.seed = 1;
    options.image_size = 448;
    const auto t0 = std::chrono::steady_clock::now();
    uw::write_anole_folder(dir, config, options);
    std::cout << "wrote " << dir << " in " << seconds_since(t0) << " s\n";
  }
  auto t0 = std::chrono::steady_clock::now();
  const uw::Model model = uw::Model::load(dir, uw::WeightStorage::Mapped);
  std::cout << "loaded mapped in " << seconds_since(t0) << " s; peak RSS " << peak_rss_gib() << " GiB\n";
  const uw::Transformer tf(model);
  uw::KvCache cache(model.config(), prefill + 1);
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
  t0 = std::chrono::steady_clock::now();
  tf.forward(std::vector<int>{id(rng)}, cache, nullptr, true);
  std::cout << "one decoded token after " << prefill << ": " << seconds_since(t0) << " s; peak RSS " << peak_rss_gib()
            << " GiB (threads " << threads << ")\n";
  return 0;
}
