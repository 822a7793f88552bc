// Backbone speed: prefill and decode tokens/s for the small config and one Anole-7B-shaped
// layer, and training-step tokens/s for the small config. The machine's dense GEMM peak (a
// large Eigen float product) is measured first, in the same run, and every figure is also
// reported as a fraction of it (counter "of_peak"; Google Benchmark prints it with a "/s"
// suffix because it is computed as a rate: achieved GFLOP/s divided by the peak). Decoding
// from weights stored as BF16/F16 (mapped, as a Hugging Face folder loads) is bound by memory
// bandwidth instead: the machine's read bandwidth is measured first too, and those figures are
// reported against the bound of streaming the weight and cache bytes at it ("of_bandwidth").
// Prefill over mapped BF16 weights runs in F32 (widened blocks, Eigen) or BF16 (oneDNN's BF16
// matmul); the best library kernel, oneDNN's BF16 product at 2048^3, is measured too
// ("bf16_peak_GFLOP/s", "of_bf16_peak"); bench/prefill_torch_peer.py is PyTorch's BF16 on the
// same layer.
#include <benchmark/benchmark.h>
// GCC 12 warns that _mm512_reduce_add_ps reads the undefined half it asks for (a false positive).
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <immintrin.h>
#include <omp.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <iostream>

#include "worldmodel/backprop.h"
#include "worldmodel/bf16_matmul.h"
#include "worldmodel/optimizer.h"
#include "worldmodel/quantize_folder.h"
#include "worldmodel/transformer.h"

namespace uw = uniwm::worldmodel;

namespace {

double g_peak_gflops[3] = {0, 0, 0};  // by thread count
double g_read_gbps[3] = {0, 0, 0};     // by thread count
double g_bf16_peak_gflops[3] = {0, 0, 0};

// The best of five reads of a 1 GiB buffer (far past the caches) in GB/s: each thread sums its
// share with four vector accumulators, so the loads, not the adds, set the pace.
double measure_read_bandwidth(int threads) {
  const std::size_t n = (std::size_t{1} << 30) / sizeof(float);
  std::vector<float> buffer(n, 1.0f);
  double best = 0;
  for (int round = 0; round < 5; ++round) {
    const auto t0 = std::chrono::steady_clock::now();
    float total = 0;
#pragma omp parallel num_threads(threads) reduction(+ : total)
    {
      const std::size_t per = n / static_cast<std::size_t>(omp_get_num_threads()) / 64 * 64;
      const float* p = buffer.data() + per * static_cast<std::size_t>(omp_get_thread_num());
      __m512 a = _mm512_setzero_ps(), b = a, c = a, d = a;
      for (std::size_t i = 0; i < per; i += 64) {
        a = _mm512_add_ps(a, _mm512_loadu_ps(p + i));
        b = _mm512_add_ps(b, _mm512_loadu_ps(p + i + 16));
        c = _mm512_add_ps(c, _mm512_loadu_ps(p + i + 32));
        d = _mm512_add_ps(d, _mm512_loadu_ps(p + i + 48));
      }
      total += _mm512_reduce_add_ps(_mm512_add_ps(_mm512_add_ps(a, b), _mm512_add_ps(c, d)));
    }
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    benchmark::DoNotOptimize(total);
    best = std::max(best, sizeof(float) * static_cast<double>(n) / s / 1e9);
  }
  return best;
}

double measure_gemm_peak(int threads) {
  uw::set_num_threads(threads);
  const int n = 2048;
  uw::RowMatrix a = uw::RowMatrix::Random(n, n), b = uw::RowMatrix::Random(n, n), c(n, n);
  c.noalias() = a * b;  // warm up
  double best = 0;
  for (int rep = 0; rep < 5; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    c.noalias() = a * b;
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    best = std::max(best, 2.0 * n * n * n / s / 1e9);
  }
  benchmark::DoNotOptimize(c.data());
  return best;
}

// oneDNN's BF16 matmul at 2048^3 (x rounded to BF16 included), best of five.
double measure_bf16_peak(int threads) {
  uw::set_num_threads(threads);
  const int n = 2048;
  const uw::RowMatrix w = uw::RowMatrix::Random(n, n), x = uw::RowMatrix::Random(n, n);
  const auto wb = uw::convert_from_f32(uw::DType::BF16, std::span<const float>(w.data(), w.size()));
  uw::RowMatrix y;
  uw::bf16_matmul(wb.data(), n, n, x, y);
  double best = 0;
  for (int rep = 0; rep < 5; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    uw::bf16_matmul(wb.data(), n, n, x, y);
    best = std::max(best, 2.0 * n * n * n / std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / 1e9);
  }
  std::cerr << "oneDNN BF16 matmul: " << uw::bf16_matmul_implementation(n, n, n) << "\n";
  return best;
}

uw::ModelConfig small_config() {
  uw::ModelConfig c;
  c.vocab_size = 4096;
  c.hidden_size = 256;
  c.intermediate_size = 688;
  c.num_hidden_layers = 6;
  c.num_attention_heads = 8;
  c.num_key_value_heads = 8;
  c.max_position_embeddings = 1024;
  return c;
}

uw::ModelConfig anole_layer_config() {
  uw::ModelConfig c;
  c.vocab_size = 256;  // one layer alone: embeddings and lm_head kept negligible
  c.hidden_size = 4096;
  c.intermediate_size = 11008;
  c.num_hidden_layers = 1;
  c.num_attention_heads = 32;
  c.num_key_value_heads = 32;
  c.max_position_embeddings = 4096;
  return c;
}

// Matmul FLOPs of a forward pass over T new tokens after `past` cached ones (causal attention
// counted as computed: every query against every visible key).
double forward_flops(const uw::ModelConfig& c, int T, int past) {
  const double H = c.hidden_size, I = c.intermediate_size, KV = c.kv_dim(), V = c.vocab_size;
  const double per_token = 2.0 * (H * H * 2 + 2 * H * KV + 3 * H * I);
  double attn = 0;
  for (int t = 0; t < T; ++t) attn += 2.0 * 2.0 * H * (past + t + 1);
  return c.num_hidden_layers * (per_token * T + attn) + 2.0 * V * H * T;
}

std::vector<int> prompt(int n, int vocab) {
  std::vector<int> t(n);
  for (int i = 0; i < n; ++i) t[i] = (i * 7919) % vocab;
  return t;
}

void report(benchmark::State& state, double tokens, double flops, int threads) {
  state.counters["tokens/s"] = benchmark::Counter(tokens, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["GFLOP/s"] = benchmark::Counter(flops / 1e9, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["peak_GFLOP/s"] = g_peak_gflops[threads];
  state.SetLabel(std::to_string(threads) + " thread(s)");
}

void BM_GemmPeak(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
  uw::set_num_threads(threads);
  const int n = 2048;
  uw::RowMatrix a = uw::RowMatrix::Random(n, n), b = uw::RowMatrix::Random(n, n), c(n, n);
  for (auto _ : state) {
    c.noalias() = a * b;
    benchmark::DoNotOptimize(c.data());
  }
  report(state, 0, 2.0 * n * n * n, threads);
}

// The timed loop of a prefill benchmark: `tokens` from an empty cache, again and again; reports
// the rates and the fraction of the F32 peak, and returns the FLOPs of one prefill.
double prefill_loop(benchmark::State& state, const uw::Model& model, int tokens, int threads) {
  const uw::Transformer tf(model);
  uw::KvCache cache(model.config(), tokens + 1);
  const auto p = prompt(tokens, model.config().vocab_size);
  for (auto _ : state) {
    cache.clear();
    auto logits = tf.forward(p, cache, nullptr, true);
    benchmark::DoNotOptimize(logits.data());
  }
  const double flops = forward_flops(model.config(), tokens, 0);
  report(state, tokens, flops, threads);
  state.counters["of_peak"] = benchmark::Counter(flops / 1e9 / g_peak_gflops[threads], benchmark::Counter::kIsIterationInvariantRate);
  return flops;
}

void BM_Prefill(benchmark::State& state, uw::ModelConfig config, int tokens) {
  const int threads = static_cast<int>(state.range(0));
  uw::set_num_threads(threads);
  prefill_loop(state, uw::Model::random(config, 1), tokens, threads);
}

// The timed loop of a decode benchmark: one token after `context` cached, again and again.
void decode_after_context(benchmark::State& state, const uw::Model& model, int context) {
  const uw::Transformer tf(model);
  uw::KvCache cache(model.config(), context + 2);
  tf.forward(prompt(context, model.config().vocab_size), cache, nullptr, true);
  const int token = 5;
  for (auto _ : state) {
    cache.truncate(context);
    auto logits = tf.forward(std::span<const int>(&token, 1), cache, nullptr, true);
    benchmark::DoNotOptimize(logits.data());
  }
}

void BM_Decode(benchmark::State& state, uw::ModelConfig config, int context) {
  const int threads = static_cast<int>(state.range(0));
  uw::set_num_threads(threads);
  decode_after_context(state, uw::Model::random(config, 1), context);
  const double flops = forward_flops(config, 1, context);
  report(state, 1, flops, threads);
  state.counters["of_peak"] = benchmark::Counter(flops / 1e9 / g_peak_gflops[threads], benchmark::Counter::kIsIterationInvariantRate);
}

// A random model's folder with its matrices stored in `dtype` (I8: `uniwm model quantize`'s int8).
void write_stored(const uw::ModelConfig& config, uw::DType dtype, const std::filesystem::path& dir) {
  if (dtype != uw::DType::I8) return uw::Model::random(config, 1).save(dir, dtype, 0);
  const auto f32 = dir.string() + "_f32";
  uw::Model::random(config, 1).save(f32, uw::DType::F32, 0);
  uw::quantize_folder(f32, dir, uw::DType::I8);
  std::filesystem::remove_all(f32);
}

// Decoding one token over weights stored in `dtype` and memory-mapped, as a Hugging Face folder
// loads: the bytes it must stream are the weights' and the cache's.
void BM_DecodeStored(benchmark::State& state, uw::ModelConfig config, int context, uw::DType dtype,
                     uw::WeightStorage storage = uw::WeightStorage::Mapped) {
  const int threads = static_cast<int>(state.range(0));
  uw::set_num_threads(threads);
  const auto dir = std::filesystem::temp_directory_path() / ("uniwm_bench_" + std::to_string(::getpid()) + "_" + std::string(uw::dtype_name(dtype)));
  write_stored(config, dtype, dir);
  {
    decode_after_context(state, uw::Model::load(dir, storage), context);
    const double layer_params = 4.0 * config.hidden_size * config.hidden_size + 3.0 * config.hidden_size * config.intermediate_size;
    const double bytes = config.num_hidden_layers * (layer_params * uw::dtype_size(dtype) + 2.0 * context * config.kv_dim() * sizeof(float)) +
                         2.0 * config.vocab_size * config.hidden_size * uw::dtype_size(dtype);
    report(state, 1, forward_flops(config, 1, context), threads);
    state.counters["weight_GB/s"] = benchmark::Counter(bytes / 1e9, benchmark::Counter::kIsIterationInvariantRate);
    state.counters["of_bandwidth"] = benchmark::Counter(bytes / 1e9 / g_read_gbps[threads], benchmark::Counter::kIsIterationInvariantRate);
  }
  std::filesystem::remove_all(dir);
}

// Prefill over weights stored in `dtype` and memory-mapped, computing in `precision`.
void BM_PrefillStored(benchmark::State& state, uw::ModelConfig config, int tokens, uw::DType dtype, uw::MatmulPrecision precision) {
  const int threads = static_cast<int>(state.range(0));
  uw::set_num_threads(threads);
  const auto dir = std::filesystem::temp_directory_path() / ("uniwm_bench_prefill_" + std::to_string(::getpid()));
  write_stored(config, dtype, dir);
  {
    uw::Model model = uw::Model::load(dir, uw::WeightStorage::Mapped);
    model.set_matmul_precision(precision);
    const double flops = prefill_loop(state, model, tokens, threads);
    state.counters["bf16_peak_GFLOP/s"] = g_bf16_peak_gflops[threads];
    state.counters["of_bf16_peak"] =
        benchmark::Counter(flops / 1e9 / g_bf16_peak_gflops[threads], benchmark::Counter::kIsIterationInvariantRate);
  }
  std::filesystem::remove_all(dir);
}

// One full-training step (forward, backward, AdamW) of the small model over 300 tokens, its
// products in `precision` (BF16: mixed precision, F32 master weights and optimizer state).
void BM_TrainStep(benchmark::State& state, uw::MatmulPrecision precision) {
  const int threads = static_cast<int>(state.range(0));
  uw::set_num_threads(threads);
  const auto config = small_config();
  uw::Model model = uw::Model::random(config, 1);
  model.set_matmul_precision(precision);
  const int T = 300;
  const auto seq = prompt(T, config.vocab_size);
  uw::LossSpec spec;
  uw::CrossEntropyTerm ce;
  for (int t = 0; t + 1 < T; ++t) ce.targets.push_back({t, seq[t + 1], 1.0f});
  spec.cross_entropy.push_back(ce);
  uw::ParameterSet grads = model.weights().zeros_like();
  uw::AdamW opt(model.weights(), uw::AdamWConfig{});
  for (auto _ : state) {
    uw::zero(grads);
    uw::forward_backward(model, nullptr, seq, spec, {&grads, nullptr});
    opt.step(model.weights(), grads);
  }
  const double flops = 3.0 * forward_flops(config, T, 0);  // backward ~ 2x forward
  report(state, T, flops, threads);
  state.counters["of_peak"] = benchmark::Counter(flops / 1e9 / g_peak_gflops[threads], benchmark::Counter::kIsIterationInvariantRate);
}

}  // namespace

BENCHMARK(BM_GemmPeak)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Prefill, small_300, small_config(), 300)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Decode, small_ctx300, small_config(), 300)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Prefill, anole_layer_784, anole_layer_config(), 784)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK_CAPTURE(BM_PrefillStored, anole_layer_784_bf16_weights_f32_matmul, anole_layer_config(), 784, uw::DType::BF16,
                  uw::MatmulPrecision::F32)
    ->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK_CAPTURE(BM_PrefillStored, anole_layer_784_bf16_weights_bf16_matmul, anole_layer_config(), 784, uw::DType::BF16,
                  uw::MatmulPrecision::BF16)
    ->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Decode, anole_layer_ctx784, anole_layer_config(), 784)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
// Decode timings on this VM move by a third between runs: five repetitions, their mean, median and spread.
BENCHMARK_CAPTURE(BM_DecodeStored, anole_layer_ctx784_bf16, anole_layer_config(), 784, uw::DType::BF16)
    ->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Repetitions(5)->ReportAggregatesOnly(true);
BENCHMARK_CAPTURE(BM_DecodeStored, anole_layer_ctx784_f16, anole_layer_config(), 784, uw::DType::F16)
    ->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_DecodeStored, anole_layer_ctx784_int8, anole_layer_config(), 784, uw::DType::I8)
    ->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Repetitions(5)->ReportAggregatesOnly(true);
// The 7B step's image substep decodes after 3,471 to 4,257 positions: the cache's bytes rival the weights'.
BENCHMARK_CAPTURE(BM_DecodeStored, anole_layer_ctx4000_bf16, anole_layer_config(), 4000, uw::DType::BF16)
    ->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Repetitions(5)->ReportAggregatesOnly(true);
BENCHMARK_CAPTURE(BM_DecodeStored, anole_layer_ctx4000_int8, anole_layer_config(), 4000, uw::DType::I8)
    ->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Repetitions(5)->ReportAggregatesOnly(true);
// The weights copied into huge pages (WeightStorage::Resident), as anole7b_bench --resident loads them.
BENCHMARK_CAPTURE(BM_DecodeStored, anole_layer_ctx784_bf16_resident, anole_layer_config(), 784, uw::DType::BF16, uw::WeightStorage::Resident)
    ->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Repetitions(5)->ReportAggregatesOnly(true);
BENCHMARK_CAPTURE(BM_DecodeStored, anole_layer_ctx784_int8_resident, anole_layer_config(), 784, uw::DType::I8, uw::WeightStorage::Resident)
    ->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Repetitions(5)->ReportAggregatesOnly(true);
BENCHMARK_CAPTURE(BM_DecodeStored, anole_layer_ctx4000_bf16_resident, anole_layer_config(), 4000, uw::DType::BF16, uw::WeightStorage::Resident)
    ->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Repetitions(5)->ReportAggregatesOnly(true);
BENCHMARK_CAPTURE(BM_DecodeStored, anole_layer_ctx4000_int8_resident, anole_layer_config(), 4000, uw::DType::I8, uw::WeightStorage::Resident)
    ->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Repetitions(5)->ReportAggregatesOnly(true);
BENCHMARK_CAPTURE(BM_PrefillStored, anole_layer_784_int8_weights_bf16_matmul, anole_layer_config(), 784, uw::DType::I8,
                  uw::MatmulPrecision::BF16)
    ->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK_CAPTURE(BM_TrainStep, f32, uw::MatmulPrecision::F32)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_TrainStep, bf16, uw::MatmulPrecision::BF16)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

int main(int argc, char** argv) {
  for (int t : {1, 2}) {
    g_peak_gflops[t] = measure_gemm_peak(t);
    std::cerr << "GEMM peak (2048^3 float, " << t << " thread(s)): " << g_peak_gflops[t] << " GFLOP/s\n";
    g_read_gbps[t] = measure_read_bandwidth(t);
    g_bf16_peak_gflops[t] = measure_bf16_peak(t);
    std::cerr << "BF16 matmul peak (oneDNN, 2048^3, " << t << " thread(s)): " << g_bf16_peak_gflops[t] << " GFLOP/s\n";
    std::cerr << "read bandwidth (1 GiB, " << t << " thread(s)): " << g_read_gbps[t] << " GB/s\n";
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
