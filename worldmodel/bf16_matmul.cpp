#include "worldmodel/bf16_matmul.h"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <immintrin.h>
#include <map>
#include <mutex>
#include <omp.h>
#include <tuple>

#include "worldmodel/cpu_features.h"
#include "worldmodel/error.h"
#include "worldmodel/onednn_engine.h"

namespace uniwm::worldmodel {

namespace {

using tag = dnnl::memory::format_tag;
using dt = dnnl::memory::data_type;

struct Plan {
  dnnl::matmul primitive;
  dnnl::memory::desc a, b, c;
  std::string implementation;
};

// What a primitive is built for: C [m, n] (+)= A [m, k] B [k, n], each operand stored row-major
// as it is or as its transpose, and the thread count it will run on.
using PlanKey = std::tuple<Eigen::Index, Eigen::Index, Eigen::Index, bool, bool, bool, int>;

// Primitives by shape, layout and thread count: oneDNN builds one per combination. The prompts
// of a run have a handful of lengths; the map is cleared if it ever grows large.
const Plan& plan_for(Eigen::Index m, Eigen::Index k, Eigen::Index n, bool a_transposed, bool b_transposed, bool accumulate) {
  static std::mutex mutex;
  static std::map<PlanKey, Plan> plans;
  std::lock_guard<std::mutex> lock(mutex);
  const PlanKey key{m, k, n, a_transposed, b_transposed, accumulate, omp_get_max_threads()};
  if (auto it = plans.find(key); it != plans.end()) return it->second;
  if (plans.size() >= 256) plans.clear();
  Plan p;
  p.a = dnnl::memory::desc({m, k}, dt::bf16, a_transposed ? tag::ba : tag::ab);
  p.b = dnnl::memory::desc({k, n}, dt::bf16, b_transposed ? tag::ba : tag::ab);
  p.c = dnnl::memory::desc({m, n}, dt::f32, tag::ab);
  try {
    dnnl::primitive_attr attr;
    if (accumulate) {
      dnnl::post_ops sum;
      sum.append_sum(1.0f);
      attr.set_post_ops(sum);
    }
    const dnnl::matmul::primitive_desc pd(dnnl::matmul::desc(p.a, p.b, p.c), attr, onednn_engine());
    p.implementation = pd.impl_info_str();
    p.primitive = dnnl::matmul(pd);
  } catch (const dnnl::error& e) {
    throw Error(std::string("bf16 matmul: oneDNN has no primitive for [") + std::to_string(m) + ", " + std::to_string(k) + "] x [" +
                std::to_string(k) + ", " + std::to_string(n) + "]: " + e.what());
  }
  return plans.emplace(key, std::move(p)).first->second;
}

void run(const Plan& p, const void* a, const void* b, float* c) {
  const dnnl::engine& engine = onednn_engine();
  dnnl::memory ma(p.a, engine, const_cast<void*>(a)), mb(p.b, engine, const_cast<void*>(b)), mc(p.c, engine, c);
  dnnl::stream stream(engine);
  p.primitive.execute(stream, {{DNNL_ARG_SRC, ma}, {DNNL_ARG_WEIGHTS, mb}, {DNNL_ARG_DST, mc}});
  stream.wait();
}

std::uint16_t to_bf16(float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  if ((u & 0x7fffffffu) > 0x7f800000u) return static_cast<std::uint16_t>((u >> 16) | 0x40u);  // NaN stays NaN
  u += 0x7fffu + ((u >> 16) & 1u);  // round to nearest even
  return static_cast<std::uint16_t>(u >> 16);
}

}  // namespace

// Sixteen floats at a time with the CPU's own rounding (vcvtneps2bf16, nearest even) where it
// has it; the scalar rule covers the tail and other CPUs.
__attribute__((target("avx512f,avx512bf16,avx512vl"))) void round_block_to_bf16(const float* values, Eigen::Index n, std::uint16_t* out) {
  static const bool has_bf16 = cpu_runs_bf16();
  Eigen::Index i = 0;
  for (; has_bf16 && i + 16 <= n; i += 16)
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + i), reinterpret_cast<__m256i>(_mm512_cvtneps_pbh(_mm512_loadu_ps(values + i))));
  for (; i < n; ++i) out[i] = to_bf16(values[i]);
}

namespace {

// n floats rounded to BF16 into `out` (resized), in parallel blocks.
void round_to_bf16(const float* values, Eigen::Index n, std::vector<std::uint16_t>& out) {
  out.resize(static_cast<std::size_t>(n));
  constexpr Eigen::Index kBlock = 4096;
#pragma omp parallel for schedule(static) if (n >= 4 * kBlock)
  for (Eigen::Index b = 0; b < n; b += kBlock) round_block_to_bf16(values + b, std::min(kBlock, n - b), out.data() + b);
}

}  // namespace

void bf16_matmul(const std::byte* w, Eigen::Index rows, Eigen::Index cols, const RowMatrix& x, RowMatrix& y) {
  if (x.cols() != cols) throw Error("bf16 matmul: x has " + std::to_string(x.cols()) + " columns, the weights " + std::to_string(cols));
  const Eigen::Index t = x.rows();
  y.resize(t, rows);
  if (t == 0) return;
  thread_local std::vector<std::uint16_t> xb;
  round_to_bf16(x.data(), x.size(), xb);
  run(plan_for(t, cols, rows, false, true, false), xb.data(), w, y.data());  // W [rows, cols] row-major is W^T stored transposed
}

void bf16_product(const float* a, bool a_transposed, const float* b, bool b_transposed, Eigen::Index m, Eigen::Index k, Eigen::Index n,
                  float* c, bool accumulate) {
  if (m == 0 || n == 0) return;
  if (k == 0) {
    if (!accumulate) std::fill(c, c + m * n, 0.0f);
    return;
  }
  thread_local std::vector<std::uint16_t> ab, bb;
  round_to_bf16(a, m * k, ab);
  round_to_bf16(b, k * n, bb);
  run(plan_for(m, k, n, a_transposed, b_transposed, accumulate), ab.data(), bb.data(), c);
}

std::string bf16_matmul_implementation(Eigen::Index t, Eigen::Index rows, Eigen::Index cols) {
  return plan_for(t, cols, rows, false, true, false).implementation;
}

}  // namespace uniwm::worldmodel
