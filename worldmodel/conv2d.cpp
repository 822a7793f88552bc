#include "worldmodel/conv2d.h"

#include <atomic>
#include <dnnl.hpp>
#include <omp.h>

#include "worldmodel/error.h"
#include "worldmodel/onednn_engine.h"

namespace uniwm::worldmodel {

namespace {

using tag = dnnl::memory::format_tag;
using dt = dnnl::memory::data_type;

std::atomic<std::uint64_t> g_flops{0};

}  // namespace

struct Conv2d::Plan {
  dnnl::convolution_forward primitive;
  dnnl::memory weights;  // in the primitive's layout
  dnnl::memory bias;
  dnnl::memory::desc src, dst;
  int out_height = 0, out_width = 0;
};

ConvGeometry ConvGeometry::same(int in, int out, int kernel) {
  const int pad = kernel / 2;
  return {in, out, kernel, 1, pad, pad, pad, pad};
}

Conv2d::Conv2d(std::string name, ConvGeometry g, std::vector<float> weight, std::vector<float> bias)
    : name_(std::move(name)), geometry_(g), weight_(std::move(weight)), bias_(std::move(bias)),
      mutex_(std::make_unique<std::mutex>()) {
  if (g.in_channels <= 0 || g.out_channels <= 0 || g.kernel <= 0 || g.stride <= 0)
    throw Error(name_ + ": invalid convolution geometry");
  const std::size_t expected = static_cast<std::size_t>(g.out_channels) * g.in_channels * g.kernel * g.kernel;
  if (weight_.size() != expected)
    throw Error(name_ + ": weight has " + std::to_string(weight_.size()) + " values, expected " + std::to_string(expected));
  if (bias_.size() != static_cast<std::size_t>(g.out_channels))
    throw Error(name_ + ": bias has " + std::to_string(bias_.size()) + " values, expected " + std::to_string(g.out_channels));
}

Conv2d::~Conv2d() = default;
Conv2d::Conv2d(Conv2d&&) noexcept = default;
Conv2d& Conv2d::operator=(Conv2d&&) noexcept = default;

int Conv2d::output_size(int input_size, bool vertical) const {
  const int pad = vertical ? geometry_.pad_top + geometry_.pad_bottom : geometry_.pad_left + geometry_.pad_right;
  return (input_size + pad - geometry_.kernel) / geometry_.stride + 1;
}

const Conv2d::Plan& Conv2d::plan_for(int height, int width, bool accumulate) const {
  std::lock_guard<std::mutex> lock(*mutex_);
  auto& slot = plans_[{height, width, accumulate, omp_get_max_threads()}];
  if (slot) return *slot;
  try {
    slot = make_plan(height, width, accumulate);
  } catch (const dnnl::error& e) {
    plans_.erase({height, width, accumulate, omp_get_max_threads()});
    throw Error(name_ + ": oneDNN cannot run this convolution on a " + std::to_string(height) + "x" + std::to_string(width) +
                " input: " + e.what());
  }
  return *slot;
}

std::unique_ptr<Conv2d::Plan> Conv2d::make_plan(int height, int width, bool accumulate) const {
  const ConvGeometry& g = geometry_;
  auto plan = std::make_unique<Plan>();
  plan->out_height = output_size(height, true);
  plan->out_width = output_size(width, false);
  if (plan->out_height <= 0 || plan->out_width <= 0)
    throw Error(name_ + ": input " + std::to_string(height) + "x" + std::to_string(width) + " is smaller than the kernel");
  plan->src = dnnl::memory::desc({1, g.in_channels, height, width}, dt::f32, tag::nhwc);
  plan->dst = dnnl::memory::desc({1, g.out_channels, plan->out_height, plan->out_width}, dt::f32, tag::nhwc);
  const dnnl::memory::desc weights_any({g.out_channels, g.in_channels, g.kernel, g.kernel}, dt::f32, tag::any);
  const dnnl::memory::desc bias_md({g.out_channels}, dt::f32, tag::x);
  const dnnl::convolution_forward::desc desc(dnnl::prop_kind::forward_inference, dnnl::algorithm::convolution_direct,
                                             plan->src, weights_any, bias_md, plan->dst, {g.stride, g.stride},
                                             {g.pad_top, g.pad_left}, {g.pad_bottom, g.pad_right});
  dnnl::primitive_attr attr;
  if (accumulate) {
    dnnl::post_ops ops;
    ops.append_sum(1.0f);
    attr.set_post_ops(ops);
  }
  const dnnl::convolution_forward::primitive_desc pd(desc, attr, onednn_engine());
  plan->primitive = dnnl::convolution_forward(pd);
  const dnnl::memory plain({{g.out_channels, g.in_channels, g.kernel, g.kernel}, dt::f32, tag::oihw}, onednn_engine(),
                           const_cast<float*>(weight_.data()));
  plan->weights = dnnl::memory(pd.weights_desc(), onednn_engine());
  dnnl::stream stream(onednn_engine());
  dnnl::reorder(plain, plan->weights).execute(stream, const_cast<dnnl::memory&>(plain), plan->weights);
  stream.wait();
  plan->bias = dnnl::memory(bias_md, onednn_engine(), const_cast<float*>(bias_.data()));
  return plan;
}

void Conv2d::run(const FeatureMap& in, FeatureMap& out, bool accumulate) const {
  if (in.channels != geometry_.in_channels)
    throw Error(name_ + ": input has " + std::to_string(in.channels) + " channels, the convolution takes " +
                std::to_string(geometry_.in_channels));
  const Plan& plan = plan_for(in.height, in.width, accumulate);
  if (accumulate && (out.height != plan.out_height || out.width != plan.out_width || out.channels != geometry_.out_channels))
    throw Error(name_ + ": the residual's shape differs from the convolution's output");
  if (!accumulate) out = FeatureMap(plan.out_height, plan.out_width, geometry_.out_channels);
  dnnl::memory src(plan.src, onednn_engine(), const_cast<float*>(in.data.data()));
  dnnl::memory dst(plan.dst, onednn_engine(), out.data.data());
  dnnl::stream stream(onednn_engine());
  plan.primitive.execute(stream, {{DNNL_ARG_SRC, src},
                                  {DNNL_ARG_WEIGHTS, plan.weights},
                                  {DNNL_ARG_BIAS, plan.bias},
                                  {DNNL_ARG_DST, dst}});
  stream.wait();
  g_flops.fetch_add(2ull * plan.out_height * plan.out_width * geometry_.out_channels * geometry_.in_channels *
                        geometry_.kernel * geometry_.kernel,
                    std::memory_order_relaxed);
}

std::uint64_t Conv2d::flops_executed() { return g_flops.load(); }

FeatureMap Conv2d::forward(const FeatureMap& in) const {
  FeatureMap out;
  run(in, out, false);
  return out;
}

FeatureMap Conv2d::forward_add(const FeatureMap& in, FeatureMap accumulator) const {
  run(in, accumulator, true);
  return accumulator;
}

}  // namespace uniwm::worldmodel
