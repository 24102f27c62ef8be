#include "reference_layers.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace vprfilter::testing {
namespace {

void Require(bool condition, const std::string& what) {
  if (!condition) throw std::invalid_argument("reference: " + what);
}

void RequireRank4(const Tensor& x, const char* layer) {
  Require(x.rank() == 4,
          std::string(layer) + " expects a 4-D input, got " + ShapeToString(x.shape()));
}

int64_t Normalize(int64_t axis, int rank) {
  if (axis < 0) axis += rank;
  Require(axis >= 0 && axis < rank, "axis out of range");
  return axis;
}

// Number of windows along one dimension.
int64_t PoolOutput(int64_t in, int64_t kernel, int64_t stride, int64_t pad_begin, int64_t pad_end,
                   bool ceil_mode) {
  const int64_t span = in + pad_begin + pad_end - kernel;
  Require(span >= 0, "pooling window larger than the padded input");
  if (!ceil_mode) return span / stride + 1;
  int64_t out = static_cast<int64_t>(std::ceil(static_cast<double>(span) / stride)) + 1;
  if ((out - 1) * stride >= in + pad_begin) --out;
  return out;
}

}  // namespace

Tensor RefConvolution(const Tensor& x, const ConvolutionParams& p, const Tensor& weights,
                      const Tensor* bias) {
  RequireRank4(x, "convolution");
  const int64_t n = x.dim(0), c = x.dim(1), h = x.dim(2), w = x.dim(3);
  const int64_t o = p.out_channels, g = p.groups;
  Require(c % g == 0 && o % g == 0, "groups do not divide the channels");
  const int64_t cg = c / g, og = o / g;
  Require(weights.shape() == Shape({o, cg, p.kernel_h, p.kernel_w}), "weight shape");
  const int64_t ext_h = p.dilation_h * (p.kernel_h - 1) + 1;
  const int64_t ext_w = p.dilation_w * (p.kernel_w - 1) + 1;
  const int64_t oh = (h + p.pad_top + p.pad_bottom - ext_h) / p.stride_h + 1;
  const int64_t ow = (w + p.pad_left + p.pad_right - ext_w) / p.stride_w + 1;
  Require(oh > 0 && ow > 0, "convolution output is empty");
  Tensor y({n, o, oh, ow});
  for (int64_t b = 0; b < n; ++b) {
    for (int64_t oc = 0; oc < o; ++oc) {
      const int64_t group = oc / og;
      for (int64_t yy = 0; yy < oh; ++yy) {
        for (int64_t xx = 0; xx < ow; ++xx) {
          double sum = bias != nullptr ? bias->data()[oc] : 0.0;
          for (int64_t ic = 0; ic < cg; ++ic) {
            const int64_t in_c = group * cg + ic;
            for (int64_t ky = 0; ky < p.kernel_h; ++ky) {
              const int64_t iy = yy * p.stride_h - p.pad_top + ky * p.dilation_h;
              if (iy < 0 || iy >= h) continue;
              for (int64_t kx = 0; kx < p.kernel_w; ++kx) {
                const int64_t ix = xx * p.stride_w - p.pad_left + kx * p.dilation_w;
                if (ix < 0 || ix >= w) continue;
                const double v = x.data()[((b * c + in_c) * h + iy) * w + ix];
                const double k =
                    weights.data()[((oc * cg + ic) * p.kernel_h + ky) * p.kernel_w + kx];
                sum += v * k;
              }
            }
          }
          y.data()[((b * o + oc) * oh + yy) * ow + xx] = static_cast<float>(sum);
        }
      }
    }
  }
  return y;
}

Tensor RefReLU(const Tensor& x, float negative_slope) {
  Tensor y = x;
  for (float& v : y.values()) v = v > 0.0f ? v : v * negative_slope;
  return y;
}

Tensor RefClip(const Tensor& x, float min, float max) {
  Tensor y = x;
  for (float& v : y.values()) v = std::min(std::max(v, min), max);
  return y;
}

std::vector<RefPoolWindow> RefPoolWindows(int64_t h, int64_t w, const PoolingParams& p, int64_t& oh,
                                          int64_t& ow) {
  int64_t kh = p.kernel_h, kw = p.kernel_w, sh = p.stride_h, sw = p.stride_w;
  int64_t pt = p.pad_top, pl = p.pad_left, pb = p.pad_bottom, pr = p.pad_right;
  if (p.global) {
    kh = h;
    kw = w;
    sh = sw = 1;
    pt = pl = pb = pr = 0;
  }
  oh = PoolOutput(h, kh, sh, pt, pb, p.ceil_mode);
  ow = PoolOutput(w, kw, sw, pl, pr, p.ceil_mode);
  using Divisor = PoolingParams::AverageDivisor;
  std::vector<RefPoolWindow> windows;
  for (int64_t yy = 0; yy < oh; ++yy) {
    for (int64_t xx = 0; xx < ow; ++xx) {
      int64_t hstart = yy * sh - pt, wstart = xx * sw - pl;
      int64_t hend = hstart + kh, wend = wstart + kw;
      // Caffe's pool_size: the window clipped to the explicitly padded input.
      const int64_t caffe_size =
          (std::min(hend, h + pb) - hstart) * (std::min(wend, w + pr) - wstart);
      hstart = std::max<int64_t>(hstart, 0);
      wstart = std::max<int64_t>(wstart, 0);
      hend = std::min(hend, h);
      wend = std::min(wend, w);
      Require(hend > hstart && wend > wstart, "pooling window outside the input");
      double divisor = 0.0;
      switch (p.divisor) {
        case Divisor::kExcludePadding:
          divisor = static_cast<double>((hend - hstart) * (wend - wstart));
          break;
        case Divisor::kIncludePadding:
          divisor = static_cast<double>(kh * kw);
          break;
        case Divisor::kCaffe:
          divisor = static_cast<double>(caffe_size);
          break;
      }
      windows.push_back({hstart, hend, wstart, wend, divisor});
    }
  }
  return windows;
}

Tensor RefPooling(const Tensor& x, const PoolingParams& p) {
  RequireRank4(x, "pooling");
  const int64_t n = x.dim(0), c = x.dim(1), h = x.dim(2), w = x.dim(3);
  int64_t oh = 0, ow = 0;
  const std::vector<RefPoolWindow> windows = RefPoolWindows(h, w, p, oh, ow);
  Tensor y({n, c, oh, ow});
  for (int64_t plane = 0; plane < n * c; ++plane) {
    const float* in = x.data() + plane * h * w;
    for (size_t o = 0; o < windows.size(); ++o) {
      const RefPoolWindow& win = windows[o];
      double result = p.method == PoolMethod::kMax ? -INFINITY : 0.0;
      for (int64_t iy = win.h0; iy < win.h1; ++iy) {
        for (int64_t ix = win.w0; ix < win.w1; ++ix) {
          result = p.method == PoolMethod::kMax ? std::max<double>(result, in[iy * w + ix])
                                                : result + in[iy * w + ix];
        }
      }
      if (p.method == PoolMethod::kAverage) result /= win.divisor;
      y.data()[plane * oh * ow + static_cast<int64_t>(o)] = static_cast<float>(result);
    }
  }
  return y;
}

Tensor RefLRN(const Tensor& x, const LRNParams& p) {
  Require(x.rank() >= 2, "LRN expects a channel dimension");
  const int64_t n = x.dim(0), c = x.dim(1);
  const int64_t spatial = x.size() / (n * c);
  const int64_t pre = (p.local_size - 1) / 2;
  Tensor y(x.shape());
  for (int64_t b = 0; b < n; ++b) {
    for (int64_t ch = 0; ch < c; ++ch) {
      const int64_t first = std::max<int64_t>(ch - pre, 0);
      const int64_t last = std::min<int64_t>(ch - pre + p.local_size - 1, c - 1);
      for (int64_t s = 0; s < spatial; ++s) {
        double sum = 0.0;
        for (int64_t k = first; k <= last; ++k) {
          const double v = x.data()[(b * c + k) * spatial + s];
          sum += v * v;
        }
        const double scale = p.k + static_cast<double>(p.alpha) / p.local_size * sum;
        const int64_t i = (b * c + ch) * spatial + s;
        y.data()[i] =
            static_cast<float>(x.data()[i] / std::pow(scale, static_cast<double>(p.beta)));
      }
    }
  }
  return y;
}

Tensor RefInnerProduct(const Tensor& x, const Tensor& weights, const Tensor* bias) {
  const int64_t n = x.dim(0), in = x.size() / n;
  Require(weights.rank() == 2 && weights.dim(1) == in, "inner product weight shape");
  const int64_t o = weights.dim(0);
  Tensor y({n, o});
  for (int64_t b = 0; b < n; ++b) {
    for (int64_t oc = 0; oc < o; ++oc) {
      double sum = bias != nullptr ? bias->data()[oc] : 0.0;
      for (int64_t i = 0; i < in; ++i) {
        sum += static_cast<double>(x.data()[b * in + i]) * weights.data()[oc * in + i];
      }
      y.data()[b * o + oc] = static_cast<float>(sum);
    }
  }
  return y;
}

Tensor RefFlatten(const Tensor& x, int64_t axis) {
  Require(axis >= 1 && axis <= x.rank(), "flatten axis");
  Shape shape(x.shape().begin(), x.shape().begin() + axis);
  int64_t inner = 1;
  for (int i = static_cast<int>(axis); i < x.rank(); ++i) inner *= x.dim(i);
  shape.push_back(inner);
  Tensor y = x;
  y.Reshape(shape);
  return y;
}

Tensor RefReshape(const Tensor& x, const Shape& target) {
  Shape shape = target;
  shape[0] = x.dim(0);
  int64_t known = 1, infer = -1;
  for (size_t i = 1; i < shape.size(); ++i) {
    if (shape[i] == 0) shape[i] = x.dim(static_cast<int>(i));
    if (shape[i] == -1) {
      infer = static_cast<int64_t>(i);
    } else {
      known *= shape[i];
    }
  }
  if (infer >= 0) shape[infer] = x.size() / x.dim(0) / known;
  Tensor y = x;
  y.Reshape(shape);
  return y;
}

Tensor RefConcat(const std::vector<const Tensor*>& xs, int64_t axis) {
  Require(!xs.empty(), "concat without inputs");
  const int rank = xs[0]->rank();
  axis = Normalize(axis, rank);
  Shape shape = xs[0]->shape();
  shape[axis] = 0;
  for (const Tensor* t : xs) shape[axis] += t->dim(static_cast<int>(axis));
  int64_t outer = 1, inner = 1;
  for (int64_t d = 0; d < axis; ++d) outer *= shape[d];
  for (int64_t d = axis + 1; d < rank; ++d) inner *= shape[d];
  Tensor y(shape);
  const int64_t out_row = shape[axis] * inner;
  int64_t offset = 0;
  for (const Tensor* t : xs) {
    const int64_t row = t->dim(static_cast<int>(axis)) * inner;
    for (int64_t o = 0; o < outer; ++o) {
      for (int64_t i = 0; i < row; ++i) y.data()[o * out_row + offset + i] = t->data()[o * row + i];
    }
    offset += row;
  }
  return y;
}

Tensor RefAdd(const std::vector<const Tensor*>& xs) {
  Tensor y(xs.at(0)->shape());
  for (int64_t i = 0; i < y.size(); ++i) {
    double sum = 0.0;
    for (const Tensor* t : xs) {
      Require(t->shape() == y.shape(), "add of different shapes");
      sum += t->data()[i];
    }
    y.data()[i] = static_cast<float>(sum);
  }
  return y;
}

Tensor RefSoftmax(const Tensor& x, const SoftmaxParams& p) {
  const int rank = x.rank();
  const int64_t axis = Normalize(p.axis, rank);
  int64_t outer = 1, length = 1, inner = 1;
  for (int64_t d = 0; d < rank; ++d) {
    if (d < axis) {
      outer *= x.dim(static_cast<int>(d));
    } else if (d == axis || p.flatten_from_axis) {
      length *= x.dim(static_cast<int>(d));
    } else {
      inner *= x.dim(static_cast<int>(d));
    }
  }
  Tensor y(x.shape());
  for (int64_t o = 0; o < outer; ++o) {
    for (int64_t i = 0; i < inner; ++i) {
      auto at = [&](int64_t k) { return (o * length + k) * inner + i; };
      double max = -INFINITY;
      for (int64_t k = 0; k < length; ++k) max = std::max<double>(max, x.data()[at(k)]);
      double sum = 0.0;
      for (int64_t k = 0; k < length; ++k) sum += std::exp(x.data()[at(k)] - max);
      for (int64_t k = 0; k < length; ++k) {
        const double shifted = x.data()[at(k)] - max;
        y.data()[at(k)] =
            static_cast<float>(p.log ? shifted - std::log(sum) : std::exp(shifted) / sum);
      }
    }
  }
  return y;
}

Tensor RefChannelAffine(const Tensor& x, const Tensor& scale, const Tensor& shift) {
  const int64_t n = x.dim(0), c = x.dim(1), spatial = x.size() / (n * c);
  Require(scale.size() == c && shift.size() == c, "affine blob size");
  Tensor y(x.shape());
  for (int64_t b = 0; b < n; ++b) {
    for (int64_t ch = 0; ch < c; ++ch) {
      for (int64_t s = 0; s < spatial; ++s) {
        const int64_t i = (b * c + ch) * spatial + s;
        y.data()[i] = static_cast<float>(static_cast<double>(scale.data()[ch]) * x.data()[i] +
                                         shift.data()[ch]);
      }
    }
  }
  return y;
}

Tensor RefPad(const Tensor& x, const PadParams& p) {
  RequireRank4(x, "pad");
  Require(p.pads.size() == 8, "pad expects 8 values");
  Shape shape = x.shape();
  for (int d = 0; d < 4; ++d) shape[d] += p.pads[d] + p.pads[d + 4];
  Tensor y(shape, p.value);
  for (int64_t b = 0; b < x.dim(0); ++b) {
    for (int64_t c = 0; c < x.dim(1); ++c) {
      for (int64_t h = 0; h < x.dim(2); ++h) {
        for (int64_t w = 0; w < x.dim(3); ++w) {
          const int64_t ob = b + p.pads[0], oc = c + p.pads[1], oh = h + p.pads[2],
                        ow = w + p.pads[3];
          if (ob < 0 || oc < 0 || oh < 0 || ow < 0 || ob >= shape[0] || oc >= shape[1] ||
              oh >= shape[2] || ow >= shape[3]) {
            continue;  // cropped by a negative pad
          }
          y.data()[((ob * shape[1] + oc) * shape[2] + oh) * shape[3] + ow] =
              x.data()[((b * x.dim(1) + c) * x.dim(2) + h) * x.dim(3) + w];
        }
      }
    }
  }
  return y;
}

Tensor RefLayer(const LayerDef& layer, const std::vector<const Tensor*>& in) {
  auto blob = [&](size_t i) -> const Tensor* {
    return i < layer.blobs.size() ? &layer.blobs[i] : nullptr;
  };
  switch (layer.type) {
    case LayerType::kConvolution: {
      const auto& p = std::get<ConvolutionParams>(layer.params);
      return RefConvolution(*in.at(0), p, layer.blobs.at(0), p.has_bias ? blob(1) : nullptr);
    }
    case LayerType::kReLU:
      return RefReLU(*in.at(0), std::get<ReLUParams>(layer.params).negative_slope);
    case LayerType::kClip: {
      const auto& p = std::get<ClipParams>(layer.params);
      return RefClip(*in.at(0), p.min, p.max);
    }
    case LayerType::kPooling:
      return RefPooling(*in.at(0), std::get<PoolingParams>(layer.params));
    case LayerType::kLRN:
      return RefLRN(*in.at(0), std::get<LRNParams>(layer.params));
    case LayerType::kInnerProduct: {
      const auto& p = std::get<InnerProductParams>(layer.params);
      Require(layer.blobs.at(0).dim(0) == p.out_features, "inner product out_features");
      return RefInnerProduct(*in.at(0), layer.blobs.at(0), p.has_bias ? blob(1) : nullptr);
    }
    case LayerType::kFlatten:
      return RefFlatten(*in.at(0), std::get<FlattenParams>(layer.params).axis);
    case LayerType::kReshape:
      return RefReshape(*in.at(0), std::get<ReshapeParams>(layer.params).shape);
    case LayerType::kConcat:
      return RefConcat(in, std::get<ConcatParams>(layer.params).axis);
    case LayerType::kAdd:
      return RefAdd(in);
    case LayerType::kDropout:
    case LayerType::kIdentity:
      return *in.at(0);
    case LayerType::kSoftmax:
      return RefSoftmax(*in.at(0), std::get<SoftmaxParams>(layer.params));
    case LayerType::kChannelAffine:
      return RefChannelAffine(*in.at(0), layer.blobs.at(0), layer.blobs.at(1));
    case LayerType::kPad:
      return RefPad(*in.at(0), std::get<PadParams>(layer.params));
    case LayerType::kMatMul:
    case LayerType::kLayerNorm:
    case LayerType::kUnary:
    case LayerType::kBinary:
    case LayerType::kTranspose:
    case LayerType::kConstant:
    case LayerType::kReduce:
    case LayerType::kSlice:
      break;  // the transformer family has its references in transformer_layers_test.cc
  }
  throw std::invalid_argument("reference: no reference for this layer type");
}

void RefZeroChannels(Tensor& x, const std::vector<int64_t>& channels) {
  const int64_t n = x.dim(0), c = x.dim(1), spatial = x.size() / (n * c);
  for (int64_t b = 0; b < n; ++b) {
    for (int64_t ch : channels) {
      std::fill_n(x.data() + (b * c + ch) * spatial, spatial, 0.0f);
    }
  }
}

std::map<std::string, Tensor> RunReference(const NetworkDef& def, const Tensor& input,
                                           const std::vector<ChannelZeroing>& zeroings) {
  std::map<std::string, Tensor> values;
  values[def.input_name] = input;
  for (const LayerDef& layer : def.layers) {
    std::vector<const Tensor*> in;
    for (const std::string& name : layer.inputs) in.push_back(&values.at(name));
    Tensor out = RefLayer(layer, in);
    for (const ChannelZeroing& z : zeroings) {
      if (z.layer == layer.name) RefZeroChannels(out, z.channels);
    }
    values[layer.name] = std::move(out);
  }
  return values;
}

}  // namespace vprfilter::testing
