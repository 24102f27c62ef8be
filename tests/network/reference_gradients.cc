#include "reference_gradients.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

#include "reference_layers.h"

namespace vprfilter::testing {
namespace {

Tensor ConvolutionGradient(const Tensor& x, const ConvolutionParams& p, const Tensor& weights,
                           const Tensor& dy) {
  const int64_t n = x.dim(0), c = x.dim(1), h = x.dim(2), w = x.dim(3);
  const int64_t oc = dy.dim(1), oh = dy.dim(2), ow = dy.dim(3);
  const int64_t in_per_group = c / p.groups, out_per_group = oc / p.groups;
  std::vector<double> dx(x.size(), 0.0);
  for (int64_t b = 0; b < n; ++b) {
    for (int64_t o = 0; o < oc; ++o) {
      const int64_t group = o / out_per_group;
      for (int64_t oy = 0; oy < oh; ++oy) {
        for (int64_t ox = 0; ox < ow; ++ox) {
          const double g = dy.data()[((b * oc + o) * oh + oy) * ow + ox];
          for (int64_t i = 0; i < in_per_group; ++i) {
            const int64_t ic = group * in_per_group + i;
            for (int64_t ky = 0; ky < p.kernel_h; ++ky) {
              const int64_t iy = oy * p.stride_h - p.pad_top + ky * p.dilation_h;
              if (iy < 0 || iy >= h) continue;
              for (int64_t kx = 0; kx < p.kernel_w; ++kx) {
                const int64_t ix = ox * p.stride_w - p.pad_left + kx * p.dilation_w;
                if (ix < 0 || ix >= w) continue;
                const float wt =
                    weights.data()[((o * in_per_group + i) * p.kernel_h + ky) * p.kernel_w + kx];
                dx[((b * c + ic) * h + iy) * w + ix] += g * wt;
              }
            }
          }
        }
      }
    }
  }
  Tensor out(x.shape());
  for (int64_t i = 0; i < out.size(); ++i) out.data()[i] = static_cast<float>(dx[i]);
  return out;
}

Tensor PoolingGradient(const Tensor& x, const PoolingParams& p, const Tensor& dy) {
  const int64_t h = x.dim(2), w = x.dim(3);
  int64_t oh = 0, ow = 0;
  const std::vector<RefPoolWindow> windows = RefPoolWindows(h, w, p, oh, ow);
  Tensor dx(x.shape());
  for (int64_t plane = 0; plane < x.dim(0) * x.dim(1); ++plane) {
    const float* in = x.data() + plane * h * w;
    float* d = dx.data() + plane * h * w;
    for (size_t o = 0; o < windows.size(); ++o) {
      const RefPoolWindow& win = windows[o];
      const float g = dy.data()[plane * oh * ow + static_cast<int64_t>(o)];
      if (p.method == PoolMethod::kMax) {
        int64_t best = win.h0 * w + win.w0;
        for (int64_t iy = win.h0; iy < win.h1; ++iy) {
          for (int64_t ix = win.w0; ix < win.w1; ++ix) {
            if (in[iy * w + ix] > in[best]) best = iy * w + ix;
          }
        }
        d[best] += g;
      } else {
        for (int64_t iy = win.h0; iy < win.h1; ++iy) {
          for (int64_t ix = win.w0; ix < win.w1; ++ix) {
            d[iy * w + ix] += static_cast<float>(g / win.divisor);
          }
        }
      }
    }
  }
  return dx;
}

// y_c = x_c / s_c^beta, s_c = k + alpha / n * sum_{j in N(c)} x_j^2, so
// dx_i = dy_i s_i^-beta - 2 alpha beta / n * x_i * sum_{c: i in N(c)} dy_c x_c s_c^(-beta-1).
Tensor LRNGradient(const Tensor& x, const LRNParams& p, const Tensor& dy) {
  const int64_t n = x.dim(0), c = x.dim(1), spatial = x.size() / (n * c);
  const int64_t pre = (p.local_size - 1) / 2;
  const double alpha = p.alpha, beta = p.beta, size = static_cast<double>(p.local_size);
  auto at = [&](int64_t b, int64_t ch, int64_t s) { return (b * c + ch) * spatial + s; };
  Tensor dx(x.shape());
  std::vector<double> scale(c);
  for (int64_t b = 0; b < n; ++b) {
    for (int64_t s = 0; s < spatial; ++s) {
      for (int64_t ch = 0; ch < c; ++ch) {
        double sum = 0;
        for (int64_t j = std::max<int64_t>(ch - pre, 0);
             j <= std::min<int64_t>(ch - pre + p.local_size - 1, c - 1); ++j) {
          sum += static_cast<double>(x.data()[at(b, j, s)]) * x.data()[at(b, j, s)];
        }
        scale[ch] = p.k + alpha / size * sum;
      }
      for (int64_t i = 0; i < c; ++i) {
        double cross = 0;
        for (int64_t ch = 0; ch < c; ++ch) {
          if (i < ch - pre || i > ch - pre + p.local_size - 1) continue;
          cross += dy.data()[at(b, ch, s)] * static_cast<double>(x.data()[at(b, ch, s)]) *
                   std::pow(scale[ch], -beta - 1);
        }
        dx.data()[at(b, i, s)] =
            static_cast<float>(dy.data()[at(b, i, s)] * std::pow(scale[i], -beta) -
                               2 * alpha * beta / size * x.data()[at(b, i, s)] * cross);
      }
    }
  }
  return dx;
}

}  // namespace

std::vector<Tensor> RefLayerGradient(const LayerDef& layer, const std::vector<const Tensor*>& in,
                                     const Tensor& dy) {
  const Tensor& x = *in.at(0);
  switch (layer.type) {
    case LayerType::kConvolution:
      return {
          ConvolutionGradient(x, std::get<ConvolutionParams>(layer.params), layer.blobs.at(0), dy)};
    case LayerType::kReLU:
    case LayerType::kClip: {
      Tensor dx(x.shape());
      for (int64_t i = 0; i < x.size(); ++i) {
        const float v = x.data()[i];
        float slope = 1;
        if (layer.type == LayerType::kReLU) {
          slope = v > 0 ? 1.0f : std::get<ReLUParams>(layer.params).negative_slope;
        } else {
          const auto& p = std::get<ClipParams>(layer.params);
          slope = v > p.min && v < p.max ? 1.0f : 0.0f;
        }
        dx.data()[i] = slope * dy.data()[i];
      }
      return {dx};
    }
    case LayerType::kPooling:
      return {PoolingGradient(x, std::get<PoolingParams>(layer.params), dy)};
    case LayerType::kLRN:
      return {LRNGradient(x, std::get<LRNParams>(layer.params), dy)};
    case LayerType::kConcat: {  // along channels
      std::vector<Tensor> out;
      const int64_t n = dy.dim(0), c = dy.dim(1), spatial = dy.size() / (n * c);
      int64_t offset = 0;
      for (const Tensor* t : in) {
        Tensor part(t->shape());
        const int64_t pc = t->dim(1);
        for (int64_t b = 0; b < n; ++b) {
          std::copy_n(dy.data() + (b * c + offset) * spatial, pc * spatial,
                      part.data() + b * pc * spatial);
        }
        offset += pc;
        out.push_back(std::move(part));
      }
      return out;
    }
    case LayerType::kAdd:
      return std::vector<Tensor>(in.size(), dy);
    case LayerType::kDropout:
    case LayerType::kIdentity:
      return {dy};
    case LayerType::kChannelAffine: {
      Tensor dx(x.shape());
      const int64_t n = x.dim(0), c = x.dim(1), spatial = x.size() / (n * c);
      for (int64_t i = 0; i < x.size(); ++i) {
        dx.data()[i] = layer.blobs.at(0).data()[(i / spatial) % c] * dy.data()[i];
      }
      return {dx};
    }
    default:
      throw std::invalid_argument("reference: no gradient for layer '" + layer.name + "'");
  }
}

Tensor RunReferenceGradient(const NetworkDef& def, const Tensor& input, const std::string& output,
                            const Tensor& output_gradient) {
  const std::map<std::string, Tensor> values = RunReference(def, input);
  std::map<std::string, Tensor> gradients;
  gradients[output] = output_gradient;
  for (auto it = def.layers.rbegin(); it != def.layers.rend(); ++it) {
    const auto g = gradients.find(it->name);
    if (g == gradients.end()) continue;  // not on a path to `output`
    std::vector<const Tensor*> in;
    for (const std::string& name : it->inputs) in.push_back(&values.at(name));
    const std::vector<Tensor> terms = RefLayerGradient(*it, in, g->second);
    for (size_t i = 0; i < terms.size(); ++i) {
      const auto [sum, fresh] = gradients.emplace(it->inputs[i], terms[i]);
      if (fresh) continue;
      for (int64_t k = 0; k < terms[i].size(); ++k) sum->second.data()[k] += terms[i].data()[k];
    }
  }
  const auto g = gradients.find(def.input_name);
  if (g == gradients.end())
    throw std::invalid_argument("reference: the output is not computed from the input");
  return g->second;
}

}  // namespace vprfilter::testing
