// The CNN layers of a plan: convolution (whole, or per part of a concatenation kept in parts),
// inner product, pooling, LRN, the per-channel affine and constant padding.

#include "plan_builder.h"

#include <algorithm>
#include <cstring>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

// ComputePrecision::kFloat32Winograd: oneDNN's Winograd F(4x4, 3x3) kernel for the 3x3 stride-1
// convolutions it has one for (f32, channel counts that are multiples of 16 on AVX-512), direct
// convolution everywhere else and wherever oneDNN refuses Winograd.
dnnl::convolution_forward::primitive_desc ConvolutionPrimitive(
    const ConvolutionParams& p, bool winograd, const memory::desc& src, const memory::desc& weights,
    const memory::desc& bias, const memory::desc& dst, const dnnl::primitive_attr& attr,
    const dnnl::engine& engine) {
  const auto make = [&](dnnl::algorithm algorithm) {
    dnnl::convolution_forward::desc desc(dnnl::prop_kind::forward_inference, algorithm, src,
                                         weights, bias, dst, {p.stride_h, p.stride_w},
                                         {p.dilation_h - 1, p.dilation_w - 1},
                                         {p.pad_top, p.pad_left}, {p.pad_bottom, p.pad_right});
    return dnnl::convolution_forward::primitive_desc(desc, attr, engine);
  };
  if (winograd && p.kernel_h == 3 && p.kernel_w == 3 && p.stride_h == 1 && p.stride_w == 1 &&
      p.dilation_h == 1 && p.dilation_w == 1 && p.groups == 1) {
    try {
      return make(dnnl::algorithm::convolution_winograd);
    } catch (const dnnl::error&) {
      // Not for these channels, layouts or this CPU: direct below.
    }
  }
  return make(dnnl::algorithm::convolution_direct);
}

}  // namespace

int ExecutionPlan::Builder::Convolution(const LayerDef& node, int in, const Dims& out_dims,
                                        const dnnl::post_ops& ops, int sum_into) {
  const auto& p = std::get<ConvolutionParams>(node.params);
  const Dims& in_dims = plan_.values_[in].md.dims();
  const bool grouped = p.groups > 1;
  const Dims w_dims = ConvolutionWeightDims(p, in_dims[1]);
  const bool has_bias = p.has_bias && node.blobs.size() > 1;
  memory::desc bias_md = has_bias ? PlainDesc({p.out_channels}) : memory::desc();
  const auto pd = ConvolutionPrimitive(
      p, Winograd(), ProductAny(in_dims), ProductAny(w_dims), bias_md,
      sum_into >= 0 ? plan_.values_[sum_into].md : AnyDesc(out_dims), Attr(ops), plan_.engine_);
  const int src = Reordered(in, pd.src_desc());
  memory weights = WeightsMemory(plan_.engine_, stream_, node.blobs.at(0), w_dims,
                                 grouped ? memory::format_tag::goihw : memory::format_tag::oihw,
                                 pd.weights_desc());
  // With a sum post-op the result is written over the addend, in its buffer.
  const int out = sum_into >= 0 ? View(sum_into, pd.dst_desc()) : NewValue(pd.dst_desc());
  Step& step = AddStep(dnnl::convolution_forward(pd), pd.scratchpad_desc().get_size());
  step.args[DNNL_ARG_WEIGHTS] = weights;
  if (has_bias) {
    step.args[DNNL_ARG_BIAS] = WeightsMemory(plan_.engine_, stream_, node.blobs[1],
                                             {p.out_channels}, memory::format_tag::a, bias_md);
  }
  step.value_args = {{DNNL_ARG_SRC, src}, {DNNL_ARG_DST, out}};
  if (src != in) ReleaseLater(src);  // the reordered copy is read by this step only
  return out;
}

int ExecutionPlan::Builder::SplitConvolution(const LayerDef& node, const std::vector<Part>& parts,
                                             const Dims& out_dims, const dnnl::post_ops& ops) {
  const auto& p = std::get<ConvolutionParams>(node.params);
  const Tensor& w = node.blobs.at(0);  // O x I x KH x KW
  const int64_t in_channels = w.dim(1), kernel = w.dim(2) * w.dim(3);
  const bool has_bias = p.has_bias && node.blobs.size() > 1;
  int out = -1;
  memory::desc dst_md;
  int64_t offset = 0;
  for (size_t k = 0; k < parts.size(); ++k) {
    const Part& part = parts[k];
    Dims in_dims = plan_.values_[part.value].md.dims();
    const Dims w_dims{p.out_channels, part.channels, p.kernel_h, p.kernel_w};
    Tensor slice({p.out_channels, part.channels, p.kernel_h, p.kernel_w});
    for (int64_t o = 0; o < p.out_channels; ++o) {
      std::memcpy(slice.data() + o * part.channels * kernel,
                  w.data() + (o * in_channels + offset) * kernel,
                  static_cast<size_t>(part.channels * kernel) * sizeof(float));
    }
    offset += part.channels;
    dnnl::post_ops part_ops;
    if (k > 0) part_ops.append_sum(1.0f);
    if (k + 1 == parts.size()) {
      for (int i = 0; i < ops.len(); ++i) {
        float scale = 0, alpha = 0, beta = 0;
        dnnl::algorithm alg;
        ops.get_params_eltwise(i, scale, alg, alpha, beta);
        part_ops.append_eltwise(scale, alg, alpha, beta);
      }
    }
    const bool bias = has_bias && k == 0;
    const memory::desc bias_md = bias ? PlainDesc({p.out_channels}) : memory::desc();
    const auto pd =
        ConvolutionPrimitive(p, Winograd(), ProductAny(in_dims), ProductAny(w_dims), bias_md,
                             k == 0 ? AnyDesc(out_dims) : dst_md, Attr(part_ops), plan_.engine_);
    if (k == 0) {
      dst_md = pd.dst_desc();
      out = NewValue(dst_md);
    }
    const int src = Reordered(part.value, pd.src_desc());
    Step& step = AddStep(dnnl::convolution_forward(pd), pd.scratchpad_desc().get_size());
    step.args[DNNL_ARG_WEIGHTS] = WeightsMemory(plan_.engine_, stream_, slice, w_dims,
                                                memory::format_tag::oihw, pd.weights_desc());
    if (bias) {
      step.args[DNNL_ARG_BIAS] = WeightsMemory(plan_.engine_, stream_, node.blobs[1],
                                               {p.out_channels}, memory::format_tag::a, bias_md);
    }
    step.value_args = {{DNNL_ARG_SRC, src}, {DNNL_ARG_DST, out}};
    if (src != part.value) ReleaseLater(src);
  }
  return out;
}

int ExecutionPlan::Builder::InnerProduct(const LayerDef& node, int in, const Dims& out_dims,
                                         const dnnl::post_ops& ops) {
  const Dims& in_dims = plan_.values_[in].md.dims();
  const Tensor& w = node.blobs.at(0);
  int64_t in_features = 1;
  for (size_t i = 1; i < in_dims.size(); ++i) in_features *= in_dims[i];
  if (w.dim(1) != in_features) {
    throw Error("layer '" + node.name + "': weights expect " + std::to_string(w.dim(1)) +
                " inputs, the layer receives " + std::to_string(in_features));
  }
  Dims w_dims = in_dims;
  w_dims[0] = w.dim(0);
  const bool has_bias = std::get<InnerProductParams>(node.params).has_bias && node.blobs.size() > 1;
  memory::desc bias_md = has_bias ? PlainDesc({w.dim(0)}) : memory::desc();
  dnnl::inner_product_forward::desc desc(dnnl::prop_kind::forward_inference, ProductAny(in_dims),
                                         ProductAny(w_dims), bias_md, AnyDesc(out_dims));
  dnnl::inner_product_forward::primitive_desc pd(desc, Attr(ops), plan_.engine_);
  const int src = Reordered(in, pd.src_desc());
  memory weights =
      WeightsMemory(plan_.engine_, stream_, w, w_dims, PlainTag(w_dims.size()), pd.weights_desc());
  const int out = NewValue(pd.dst_desc());
  Step& step = AddStep(dnnl::inner_product_forward(pd), pd.scratchpad_desc().get_size());
  step.args[DNNL_ARG_WEIGHTS] = weights;
  if (has_bias) {
    step.args[DNNL_ARG_BIAS] = WeightsMemory(plan_.engine_, stream_, node.blobs[1], {w.dim(0)},
                                             memory::format_tag::a, bias_md);
  }
  step.value_args = {{DNNL_ARG_SRC, src}, {DNNL_ARG_DST, out}};
  if (src != in) ReleaseLater(src);
  return out;
}

int ExecutionPlan::Builder::Pooling(const LayerDef& node, int in, const Dims& out_dims) {
  const auto& p = std::get<PoolingParams>(node.params);
  const Dims& in_dims = plan_.values_[in].md.dims();
  const PoolingWindow window = PoolingGeometry(p, in_dims, out_dims);
  const Dims &kernel = window.kernel, &strides = window.strides, &pad_l = window.pad_l;
  dnnl::pooling_forward::desc desc(dnnl::prop_kind::forward_inference, window.algorithm,
                                   plan_.values_[in].md, AnyDesc(out_dims), strides, kernel, pad_l,
                                   window.pad_r);
  dnnl::pooling_forward::primitive_desc pd(desc, Attr(), plan_.engine_);
  const int out = NewValue(pd.dst_desc());
  Step& step = AddStep(dnnl::pooling_forward(pd), pd.scratchpad_desc().get_size());
  step.value_args = {{DNNL_ARG_SRC, in}, {DNNL_ARG_DST, out}};
  if (!window.caffe_border) return out;

  // oneDNN divided every window by the full kernel; Caffe divides the windows that reach into
  // the ceil-rounded border by their part inside [-pad, size + pad_end): rescale per position.
  const int64_t oh = out_dims[2], ow = out_dims[3];
  memory factor(PlainDesc({1, 1, oh, ow}), plan_.engine_);
  float* f = static_cast<float*>(factor.get_data_handle());
  for (int64_t y = 0; y < oh; ++y) {
    const int64_t top = y * strides[0] - pad_l[0];
    const int64_t rows = std::min(top + kernel[0], in_dims[2] + p.pad_bottom) - top;
    for (int64_t x = 0; x < ow; ++x) {
      const int64_t left = x * strides[1] - pad_l[1];
      const int64_t cols = std::min(left + kernel[1], in_dims[3] + p.pad_right) - left;
      f[y * ow + x] = static_cast<float>(kernel[0] * kernel[1]) / static_cast<float>(rows * cols);
    }
  }
  AddRefs(out, 1);
  const int scaled = Binary(dnnl::algorithm::binary_mul, out, -1, factor);
  ReleaseLater(out);
  return scaled;
}

int ExecutionPlan::Builder::Lrn(const LayerDef& node, int in) {
  const auto& p = std::get<LRNParams>(node.params);
  const memory::desc& md = plan_.values_[in].md;
  dnnl::lrn_forward::desc desc(dnnl::prop_kind::forward_inference,
                               dnnl::algorithm::lrn_across_channels, md, p.local_size, p.alpha,
                               p.beta, p.k);
  dnnl::lrn_forward::primitive_desc pd(desc, Attr(), plan_.engine_);
  const int out = NewValue(pd.dst_desc());
  Step& step = AddStep(dnnl::lrn_forward(pd), pd.scratchpad_desc().get_size());
  step.value_args = {{DNNL_ARG_SRC, in}, {DNNL_ARG_DST, out}};
  return out;
}

int ExecutionPlan::Builder::ChannelAffine(const LayerDef& node, int in, const Dims& out_dims) {
  const int64_t channels = out_dims[1];
  const memory::desc cmd = ChannelDesc(channels, out_dims.size());
  memory scale = WeightsMemory(plan_.engine_, stream_, node.blobs.at(0), cmd.dims(),
                               PlainTag(out_dims.size()), cmd);
  memory shift = WeightsMemory(plan_.engine_, stream_, node.blobs.at(1), cmd.dims(),
                               PlainTag(out_dims.size()), cmd);
  const int scaled = Binary(dnnl::algorithm::binary_mul, in, -1, scale);
  AddRefs(scaled, 1);
  const int out = Binary(dnnl::algorithm::binary_add, scaled, -1, shift);
  ReleaseLater(scaled);
  return out;
}

int ExecutionPlan::Builder::Pad(const LayerDef& node, int in, const Dims& out_dims) {
  const auto& p = std::get<PadParams>(node.params);
  if (out_dims.size() != 4 || p.pads[1] != 0 || p.pads[5] != 0 ||
      *std::min_element(p.pads.begin(), p.pads.end()) < 0) {
    throw Error("layer '" + node.name +
                "': only non-negative spatial padding of 4-D "
                "tensors is supported");
  }
  const int src = Plain(in);
  const int out = NewValue(PlainDesc(out_dims));
  const Dims in_dims = plan_.values_[src].md.dims();
  plan_.steps_.push_back(Step{});
  Step& step = plan_.steps_.back();
  step.value_args = {{DNNL_ARG_FROM, src}, {DNNL_ARG_TO, out}};  // bound memories, read below
  const int64_t top = p.pads[2], left = p.pads[3];
  const float fill = p.value;
  step.custom = [in_dims, out_dims, top, left, fill](std::unordered_map<int, dnnl::memory>& args) {
    const float* from = static_cast<const float*>(args.at(DNNL_ARG_FROM).get_data_handle());
    float* o = static_cast<float*>(args.at(DNNL_ARG_TO).get_data_handle());
    const int64_t planes = in_dims[0] * in_dims[1], h = in_dims[2], w = in_dims[3];
    const int64_t oh = out_dims[2], ow = out_dims[3];
    std::fill(o, o + planes * oh * ow, fill);
    for (int64_t c = 0; c < planes; ++c) {
      for (int64_t y = 0; y < h; ++y) {
        std::copy(from + (c * h + y) * w, from + (c * h + y + 1) * w,
                  o + (c * oh + y + top) * ow + left);
      }
    }
  };
  if (src != in) ReleaseLater(src);
  return out;
}

}  // namespace vprfilter::internal
