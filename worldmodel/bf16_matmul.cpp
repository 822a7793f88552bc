#include "worldmodel/bf16_matmul.h"

#include <cstdint>
#include <cstring>
#include <map>
#include <mutex>
#include <omp.h>
#include <tuple>

#include "worldmodel/error.h"
#include "worldmodel/onednn_engine.h"

namespace uniwm::worldmodel {

namespace {

using tag = dnnl::memory::format_tag;
using dt = dnnl::memory::data_type;

struct Plan {
  dnnl::matmul primitive;
  dnnl::memory::desc src, weights, dst;
  std::string implementation;
};

// Primitives by (T, rows, cols, threads): oneDNN builds one per shape and thread count. The
// prompts of a run have a handful of lengths; the map is cleared if it ever grows large.
const Plan& plan_for(Eigen::Index t, Eigen::Index rows, Eigen::Index cols) {
  static std::mutex mutex;
  static std::map<std::tuple<Eigen::Index, Eigen::Index, Eigen::Index, int>, Plan> plans;
  std::lock_guard<std::mutex> lock(mutex);
  const auto key = std::make_tuple(t, rows, cols, omp_get_max_threads());
  if (auto it = plans.find(key); it != plans.end()) return it->second;
  if (plans.size() >= 256) plans.clear();
  Plan p;
  p.src = dnnl::memory::desc({t, cols}, dt::bf16, tag::ab);
  p.weights = dnnl::memory::desc({cols, rows}, dt::bf16, tag::ba);  // W [rows, cols] row-major is W^T in "ba"
  p.dst = dnnl::memory::desc({t, rows}, dt::f32, tag::ab);
  try {
    const dnnl::matmul::primitive_desc pd(dnnl::matmul::desc(p.src, p.weights, p.dst), onednn_engine());
    p.implementation = pd.impl_info_str();
    p.primitive = dnnl::matmul(pd);
  } catch (const dnnl::error& e) {
    throw Error(std::string("bf16 matmul: oneDNN has no primitive for [") + std::to_string(t) + ", " + std::to_string(cols) + "] x [" +
                std::to_string(cols) + ", " + std::to_string(rows) + "]: " + e.what());
  }
  return plans.emplace(key, std::move(p)).first->second;
}

std::uint16_t to_bf16(float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  if ((u & 0x7fffffffu) > 0x7f800000u) return static_cast<std::uint16_t>((u >> 16) | 0x40u);  // NaN stays NaN
  u += 0x7fffu + ((u >> 16) & 1u);  // round to nearest even
  return static_cast<std::uint16_t>(u >> 16);
}

}  // namespace

void bf16_matmul(const std::byte* w, Eigen::Index rows, Eigen::Index cols, const RowMatrix& x, RowMatrix& y) {
  if (x.cols() != cols) throw Error("bf16 matmul: x has " + std::to_string(x.cols()) + " columns, the weights " + std::to_string(cols));
  const Eigen::Index t = x.rows();
  y.resize(t, rows);
  if (t == 0) return;
  std::vector<std::uint16_t> xb(static_cast<std::size_t>(t * cols));
  const float* xs = x.data();
#pragma omp parallel for schedule(static)
  for (Eigen::Index i = 0; i < t * cols; ++i) xb[static_cast<std::size_t>(i)] = to_bf16(xs[i]);
  const Plan& p = plan_for(t, rows, cols);
  const dnnl::engine& engine = onednn_engine();
  dnnl::memory src(p.src, engine, xb.data()), weights(p.weights, engine, const_cast<std::byte*>(w)), dst(p.dst, engine, y.data());
  dnnl::stream stream(engine);
  p.primitive.execute(stream, {{DNNL_ARG_SRC, src}, {DNNL_ARG_WEIGHTS, weights}, {DNNL_ARG_DST, dst}});
  stream.wait();
}

std::string bf16_matmul_implementation(Eigen::Index t, Eigen::Index rows, Eigen::Index cols) { return plan_for(t, rows, cols).implementation; }

}  // namespace uniwm::worldmodel
