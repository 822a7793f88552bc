// Simulator speed: 64x64 frames rendered per second on one core for each style, and whole
// trajectories (sampling + rendering, no disk) per second.
#include <benchmark/benchmark.h>

#include "sim/navigation.h"
#include "worldmodel/transformer.h"

namespace us = uniwm::sim;

namespace {

void BM_Render(benchmark::State& state) {
  uniwm::worldmodel::set_num_threads(1);
  const auto style = static_cast<us::Style>(state.range(0));
  const us::World world = us::World::generate(style, 1);
  const us::Renderer renderer(world);
  std::mt19937_64 rng(1);
  const auto poses = us::sample_trajectory(world, rng, us::TrajectoryConfig{});
  cv::Mat rgb, depth;
  std::size_t k = 0;
  for (auto _ : state) {
    renderer.render((*poses)[k++ % poses->size()], rgb, state.range(1) ? &depth : nullptr);
    benchmark::DoNotOptimize(rgb.data);
  }
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.SetLabel(us::style_name(style) + (state.range(1) ? " rgb+depth" : " rgb"));
}

void BM_Trajectory(benchmark::State& state) {
  const auto style = static_cast<us::Style>(state.range(0));
  const us::World world = us::World::generate(style, 2);
  const us::Renderer renderer(world);
  std::mt19937_64 rng(2);
  cv::Mat rgb;
  long frames = 0;
  for (auto _ : state) {
    const auto poses = us::sample_trajectory(world, rng, us::TrajectoryConfig{});
    for (const auto& p : *poses) renderer.render(p, rgb);
    frames += static_cast<long>(poses->size());
  }
  state.counters["trajectories/s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["frames/trajectory"] = static_cast<double>(frames) / state.iterations();
  state.SetLabel(us::style_name(style));
}

}  // namespace

BENCHMARK(BM_Render)->ArgsProduct({{0, 1, 2, 3, 4}, {0, 1}});
BENCHMARK(BM_Trajectory)->DenseRange(0, 4);
BENCHMARK_MAIN();
