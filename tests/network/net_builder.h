#pragma once

// Small networks built in code for the engine's tests, with deterministic random weights.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <numeric>
#include <string>
#include <vector>

#include "reference_layers.h"
#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter::testing {

// Deterministic pseudo-random numbers (independent of the standard library's distributions).
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed * 0x9E3779B97F4A7C15ull + 1) {}
  float Uniform(float lo, float hi) {
    state_ = state_ * 6364136223846793005ull + 1442695040888963407ull;
    const double unit = static_cast<double>(state_ >> 11) / static_cast<double>(1ull << 53);
    return static_cast<float>(lo + (hi - lo) * unit);
  }

 private:
  uint64_t state_;
};

inline Tensor RandomTensor(const Shape& shape, Rng& rng, float lo = -1.0f, float hi = 1.0f) {
  Tensor t(shape);
  for (float& v : t.values()) v = rng.Uniform(lo, hi);
  return t;
}

// Inputs whose values are a permutation of evenly spaced numbers in (-range, range), none near 0
// or any other: the finite differences then never step across a ReLU's, a clip's or a max's
// kink at the input.
inline Tensor SeparatedInput(const Shape& shape, Rng& rng, float range = 3.0f) {
  Tensor x(shape);
  const int64_t n = x.size();
  std::vector<int64_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  for (int64_t i = n - 1; i > 0; --i) {  // Fisher-Yates with the test's generator
    const auto j = static_cast<int64_t>(rng.Uniform(0.0f, 1.0f) * static_cast<float>(i + 1));
    std::swap(order[i], order[std::min(j, i)]);
  }
  const float step = 2.0f * range / static_cast<float>(n);
  for (int64_t i = 0; i < n; ++i) {
    x.data()[i] = -range + step * (static_cast<float>(order[i]) + 0.5f);
  }
  return x;
}

// Builds a small NetworkDef in code; keeps the batch-1 reference output of every layer to know
// the shapes (channel counts for the weights).
class NetBuilder {
 public:
  explicit NetBuilder(const Shape& input_shape, uint64_t seed = 7) : rng_(seed) {
    def_.name = "test";
    def_.input_name = "data";
    def_.input_shape = input_shape;
    def_.source_format = ModelFormat::kCaffe;
    Shape single = input_shape;
    single[0] = 1;
    shapes_[def_.input_name] = RandomTensor(single, rng_);
  }

  const NetworkDef& def() const { return def_; }
  Rng& rng() { return rng_; }
  Shape ShapeOf(const std::string& name) const { return shapes_.at(name).shape(); }
  int64_t Channels(const std::string& name) const { return ShapeOf(name).at(1); }

  std::string Add(LayerDef layer) {
    if (layer.source_type.empty()) layer.source_type = LayerTypeName(layer.type);
    std::vector<const Tensor*> in;
    for (const std::string& name : layer.inputs) in.push_back(&shapes_.at(name));
    shapes_[layer.name] = RefLayer(layer, in);
    def_.layers.push_back(layer);
    return layer.name;
  }
  std::string Layer(const std::string& name, LayerType type, std::vector<std::string> inputs,
                    LayerParams params = {}) {
    LayerDef layer;
    layer.name = name;
    layer.type = type;
    layer.inputs = std::move(inputs);
    layer.params = std::move(params);
    return Add(std::move(layer));
  }
  std::string Conv(const std::string& name, const std::string& input, ConvolutionParams p) {
    LayerDef layer;
    layer.name = name;
    layer.type = LayerType::kConvolution;
    layer.inputs = {input};
    const int64_t in_channels = Channels(input) / p.groups;
    const float bound = 1.0f / std::sqrt(static_cast<float>(in_channels * p.kernel_h * p.kernel_w));
    layer.blobs.push_back(
        RandomTensor({p.out_channels, in_channels, p.kernel_h, p.kernel_w}, rng_, -bound, bound));
    if (p.has_bias) layer.blobs.push_back(RandomTensor({p.out_channels}, rng_));
    layer.params = p;
    return Add(std::move(layer));
  }
  std::string Conv(const std::string& name, const std::string& input, int64_t out, int64_t k,
                   int64_t pad = 0, int64_t stride = 1) {
    ConvolutionParams p;
    p.out_channels = out;
    p.kernel_h = p.kernel_w = k;
    p.pad_top = p.pad_left = p.pad_bottom = p.pad_right = pad;
    p.stride_h = p.stride_w = stride;
    return Conv(name, input, p);
  }
  std::string ReLU(const std::string& name, const std::string& input, float slope = 0.0f) {
    return Layer(name, LayerType::kReLU, {input}, ReLUParams{slope});
  }
  std::string Pool(const std::string& name, const std::string& input, const PoolingParams& p) {
    return Layer(name, LayerType::kPooling, {input}, p);
  }
  std::string InnerProduct(const std::string& name, const std::string& input, int64_t out,
                           bool bias = true) {
    LayerDef layer;
    layer.name = name;
    layer.type = LayerType::kInnerProduct;
    layer.inputs = {input};
    const int64_t in = NumElements(ShapeOf(input));
    const float bound = 1.0f / std::sqrt(static_cast<float>(in));
    layer.blobs.push_back(RandomTensor({out, in}, rng_, -bound, bound));
    if (bias) layer.blobs.push_back(RandomTensor({out}, rng_));
    layer.params = InnerProductParams{out, bias};
    return Add(std::move(layer));
  }
  std::string Affine(const std::string& name, const std::string& input) {
    LayerDef layer;
    layer.name = name;
    layer.type = LayerType::kChannelAffine;
    layer.source_type = "BatchNorm";
    layer.inputs = {input};
    const int64_t c = Channels(input);
    layer.blobs.push_back(RandomTensor({c}, rng_, 0.5f, 1.5f));
    layer.blobs.push_back(RandomTensor({c}, rng_, -0.5f, 0.5f));
    return Add(std::move(layer));
  }
  std::string Pad(const std::string& name, const std::string& input, std::vector<int64_t> pads,
                  float value = 0.0f) {
    return Layer(name, LayerType::kPad, {input}, PadParams{std::move(pads), value});
  }

 private:
  NetworkDef def_;
  Rng rng_;
  std::map<std::string, Tensor> shapes_;
};

inline PoolingParams Pooling(
    PoolMethod method, int64_t k, int64_t s, int64_t pad, bool ceil_mode,
    PoolingParams::AverageDivisor divisor = PoolingParams::AverageDivisor::kExcludePadding) {
  PoolingParams p;
  p.method = method;
  p.kernel_h = p.kernel_w = k;
  p.stride_h = p.stride_w = s;
  p.pad_top = p.pad_left = p.pad_bottom = p.pad_right = pad;
  p.ceil_mode = ceil_mode;
  p.divisor = divisor;
  return p;
}

}  // namespace vprfilter::testing
