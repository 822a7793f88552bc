// Chameleon VQGAN speed at the sizes UniWM runs (448 px, 784 codes) and Chameleon's own 512 px,
// with the full Anole vq_config and seeded random weights: encode (pre-processed pixels ->
// codes) and decode (codes -> pixels), 1 and 2 threads. The machine's F32 GEMM peak (oneDNN's
// sgemm, 2048^3, best of 5) is measured first in the same run; "of_peak" is the convolutions'
// GFLOP/s over it. bench/vqgan_bench.sh runs PyTorch's CPU convolutions on the same network
// right after, for the comparison in docs/PERFORMANCE.md.
#include <benchmark/benchmark.h>
#include <dnnl.hpp>

#include <chrono>
#include <iostream>
#include <memory>
#include <random>

#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/conv2d.h"
#include "worldmodel/tensor_source.h"
#include "worldmodel/transformer.h"

namespace uw = uniwm::worldmodel;

namespace {

double g_peak[3] = {0, 0, 0};

double sgemm_peak(int threads) {
  uw::set_num_threads(threads);
  const int n = 2048;
  std::vector<float> a(n * n), b(n * n), c(n * n);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1, 1);
  for (auto* v : {&a, &b})
    for (auto& x : *v) x = u(rng);
  double best = 0;
  for (int rep = 0; rep < 6; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    dnnl::sgemm('N', 'N', n, n, n, 1.0f, a.data(), n, b.data(), n, 0.0f, c.data(), n);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (rep > 0) best = std::max(best, 2.0 * n * n * n / s / 1e9);
  }
  return best;
}

const uw::ChameleonVqgan& vqgan(int size) {
  static std::map<int, std::unique_ptr<uw::ChameleonVqgan>> cache;
  auto& slot = cache[size];
  if (!slot) {
    uw::ChameleonImageProcessor processor;
    processor.set_size(size);
    const uw::RandomTensors weights(7);
    slot = std::make_unique<uw::ChameleonVqgan>(uw::VqganConfig{}, weights, processor);
  }
  return *slot;
}

uw::FeatureMap random_pixels(int size) {
  uw::FeatureMap x(size, size, 3);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1, 1);
  for (auto& v : x.data) v = u(rng);
  return x;
}

void report(benchmark::State& state, std::uint64_t flops, int threads) {
  const double per_iter = static_cast<double>(flops) / state.iterations();
  state.counters["conv_GFLOP"] = per_iter / 1e9;
  state.counters["GFLOPs"] = benchmark::Counter(per_iter / 1e9, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["of_peak"] = benchmark::Counter(per_iter / 1e9 / g_peak[threads], benchmark::Counter::kIsIterationInvariantRate);
}

void BM_Encode(benchmark::State& state) {
  const int size = static_cast<int>(state.range(0)), threads = static_cast<int>(state.range(1));
  uw::set_num_threads(threads);
  const auto& vq = vqgan(size);
  const uw::FeatureMap pixels = random_pixels(size);
  benchmark::DoNotOptimize(vq.quantize(vq.encode_latent(pixels)));  // plans and weight layouts
  const std::uint64_t before = uw::Conv2d::flops_executed();
  for (auto _ : state) benchmark::DoNotOptimize(vq.quantize(vq.encode_latent(pixels)));
  report(state, uw::Conv2d::flops_executed() - before, threads);
}

void BM_Decode(benchmark::State& state) {
  const int size = static_cast<int>(state.range(0)), threads = static_cast<int>(state.range(1));
  uw::set_num_threads(threads);
  const auto& vq = vqgan(size);
  std::vector<int> ids(vq.tokens_per_image());
  for (std::size_t i = 0; i < ids.size(); ++i) ids[i] = static_cast<int>((i * 2654435761u) % 8192);
  benchmark::DoNotOptimize(vq.decode_pixels(ids));
  const std::uint64_t before = uw::Conv2d::flops_executed();
  for (auto _ : state) benchmark::DoNotOptimize(vq.decode_pixels(ids));
  report(state, uw::Conv2d::flops_executed() - before, threads);
}

}  // namespace

BENCHMARK(BM_Encode)->Args({448, 1})->Args({448, 2})->Args({512, 1})->Args({512, 2})->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();
BENCHMARK(BM_Decode)->Args({448, 1})->Args({448, 2})->Args({512, 1})->Args({512, 2})->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();

int main(int argc, char** argv) {
  for (int t : {1, 2}) {
    g_peak[t] = sgemm_peak(t);
    std::cout << "F32 GEMM peak (oneDNN sgemm 2048^3, best of 5), " << t << " thread(s): " << g_peak[t] << " GFLOP/s\n";
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
