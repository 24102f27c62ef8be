#include "execution_plan.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <map>
#include <set>

#include "layer_geometry.h"
#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

using dnnl::memory;

// A 1 x C x 1 x ... x 1 per-channel operand for a tensor of `rank`.
memory::desc ChannelDesc(int64_t channels, size_t rank) {
  Dims dims(rank, 1);
  dims[1] = channels;
  return PlainDesc(dims);
}

std::shared_ptr<float> AllocateFloats(size_t bytes) {
  const size_t rounded = (std::max<size_t>(bytes, 64) + 63) / 64 * 64;
  void* p = std::aligned_alloc(64, rounded);
  if (p == nullptr) throw Error("out of memory allocating " + std::to_string(bytes) + " bytes");
  return std::shared_ptr<float>(static_cast<float*>(p), std::free);
}

}  // namespace

// Walks the graph once, creating primitives and assigning values to reusable buffers.
class ExecutionPlan::Builder {
 public:
  Builder(ExecutionPlan& plan, const ExecGraph& graph, int64_t batch)
      : plan_(plan), graph_(graph), batch_(batch), stream_(plan.engine_) {}

  void Build(const std::vector<int>& output_nodes, const std::vector<int>& zeroing_nodes);

 private:
  // --- values and buffers -------------------------------------------------------------------
  int NewValue(const memory::desc& md, int buffer_hint = -2) {
    Value v;
    v.md = md;
    v.buffer = buffer_hint == -2 ? AcquireBuffer(md.get_size()) : buffer_hint;
    plan_.values_.push_back(v);
    return static_cast<int>(plan_.values_.size()) - 1;
  }
  int AcquireBuffer(size_t bytes) {
    int best = -1;
    for (int b : free_buffers_) {
      if (buffer_sizes_[b] >= bytes && (best < 0 || buffer_sizes_[b] < buffer_sizes_[best])) {
        best = b;
      }
    }
    if (best < 0) {  // grow the largest free buffer rather than allocating another one
      for (int b : free_buffers_) {
        if (best < 0 || buffer_sizes_[b] > buffer_sizes_[best]) best = b;
      }
      if (best >= 0) buffer_sizes_[best] = bytes;
    }
    if (best < 0) {
      buffer_sizes_.push_back(bytes);
      buffer_refs_.push_back(0);
      return static_cast<int>(buffer_sizes_.size()) - 1;
    }
    free_buffers_.erase(best);
    return best;
  }
  void AddRefs(int value, int count) {
    const int b = plan_.values_[value].buffer;
    if (b >= 0) buffer_refs_[b] += count;
  }
  void Release(int value) {
    const int b = plan_.values_[value].buffer;
    if (b >= 0 && --buffer_refs_[b] == 0) free_buffers_.insert(b);
  }
  // For temporaries of a layer: released once the layer's result is pinned, so a buffer the
  // result shares is never put on the free list.
  void ReleaseLater(int value) { pending_release_.push_back(value); }
  // The value can be overwritten by the step consuming it (its last reader, not the input).
  bool CanOverwrite(int value) const {
    const int b = plan_.values_[value].buffer;
    return b >= 0 && buffer_refs_[b] == 1;
  }

  // --- steps --------------------------------------------------------------------------------
  Step& AddStep(dnnl::primitive primitive, size_t scratchpad_bytes) {
    scratchpad_bytes_ = std::max(scratchpad_bytes_, scratchpad_bytes);
    plan_.steps_.push_back(Step{std::move(primitive), {}, {}, {}});
    return plan_.steps_.back();
  }
  dnnl::primitive_attr Attr(const dnnl::post_ops& ops = {}) {
    dnnl::primitive_attr attr;
    attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);
    attr.set_post_ops(ops);
    return attr;
  }
  // A value of layout `md`: `value` itself if it already has it, else a reordered copy that is
  // pinned (one reference) until the caller releases it.
  int Reordered(int value, const memory::desc md) {  // by value: NewValue() may grow values_
    if (plan_.values_[value].md == md) return value;
    const int out = NewValue(md);
    AddRefs(out, 1);
    dnnl::reorder::primitive_desc pd(plan_.engine_, plan_.values_[value].md, plan_.engine_, md,
                                     Attr());
    Step& step = AddStep(dnnl::reorder(pd), pd.scratchpad_desc().get_size());
    step.value_args = {{DNNL_ARG_FROM, value}, {DNNL_ARG_TO, out}};
    return out;
  }
  int Plain(int value) { return Reordered(value, PlainDesc(plan_.values_[value].md.dims())); }

  // --- layers -------------------------------------------------------------------------------
  int Convolution(const LayerDef& node, int in, const Dims& out_dims, const dnnl::post_ops& ops);
  // A channel-concatenation kept as its parts (value, channels) instead of copied into one
  // tensor: what its readers compute per part.
  struct Part {
    int value;
    int64_t channels;
  };
  // A convolution (groups 1) of the concatenation of `parts`: one convolution per part with its
  // slice of the input channels, the later ones adding into the first's output (post-op sum);
  // `ops` (the fused activation) after the last.
  int SplitConvolution(const LayerDef& node, const std::vector<Part>& parts, const Dims& out_dims,
                       const dnnl::post_ops& ops);
  int InnerProduct(const LayerDef& node, int in, const Dims& out_dims, const dnnl::post_ops& ops);
  int Pooling(const LayerDef& node, int in, const Dims& out_dims);
  int Eltwise(dnnl::algorithm alg, float alpha, float beta, int in);
  int Binary(dnnl::algorithm alg, int a, int b_value, const memory& b_memory);
  int Layer(int node_index, const std::vector<int>& inputs, const dnnl::post_ops& fused);
  static bool FusedActivation(const LayerDef& node, dnnl::post_ops& ops);

  ExecutionPlan& plan_;
  const ExecGraph& graph_;
  const int64_t batch_;
  dnnl::stream stream_;  // for one-off weight reorders
  std::vector<size_t> buffer_sizes_;
  std::vector<int> buffer_refs_;
  std::set<int> free_buffers_;
  std::vector<int> pending_release_;
  size_t scratchpad_bytes_ = 0;
};

bool ExecutionPlan::Builder::FusedActivation(const LayerDef& node, dnnl::post_ops& ops) {
  if (node.type == LayerType::kReLU) {
    ops.append_eltwise(1.0f, dnnl::algorithm::eltwise_relu,
                       std::get<ReLUParams>(node.params).negative_slope, 0.0f);
    return true;
  }
  if (node.type == LayerType::kClip) {
    const auto& p = std::get<ClipParams>(node.params);
    ops.append_eltwise(1.0f, dnnl::algorithm::eltwise_clip, p.min, p.max);
    return true;
  }
  return false;
}

int ExecutionPlan::Builder::Convolution(const LayerDef& node, int in, const Dims& out_dims,
                                        const dnnl::post_ops& ops) {
  const auto& p = std::get<ConvolutionParams>(node.params);
  const Dims& in_dims = plan_.values_[in].md.dims();
  const bool grouped = p.groups > 1;
  const Dims w_dims = ConvolutionWeightDims(p, in_dims[1]);
  const bool has_bias = p.has_bias && node.blobs.size() > 1;
  memory::desc bias_md = has_bias ? PlainDesc({p.out_channels}) : memory::desc();
  dnnl::convolution_forward::desc desc(
      dnnl::prop_kind::forward_inference, dnnl::algorithm::convolution_direct, AnyDesc(in_dims),
      AnyDesc(w_dims), bias_md, AnyDesc(out_dims), {p.stride_h, p.stride_w},
      {p.dilation_h - 1, p.dilation_w - 1}, {p.pad_top, p.pad_left}, {p.pad_bottom, p.pad_right});
  dnnl::convolution_forward::primitive_desc pd(desc, Attr(ops), plan_.engine_);
  const int src = Reordered(in, pd.src_desc());
  memory weights = WeightsMemory(plan_.engine_, stream_, node.blobs.at(0), w_dims,
                                 grouped ? memory::format_tag::goihw : memory::format_tag::oihw,
                                 pd.weights_desc());
  const int out = NewValue(pd.dst_desc());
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
    dnnl::convolution_forward::desc desc(
        dnnl::prop_kind::forward_inference, dnnl::algorithm::convolution_direct, AnyDesc(in_dims),
        AnyDesc(w_dims), bias_md, k == 0 ? AnyDesc(out_dims) : dst_md, {p.stride_h, p.stride_w},
        {p.dilation_h - 1, p.dilation_w - 1}, {p.pad_top, p.pad_left}, {p.pad_bottom, p.pad_right});
    dnnl::convolution_forward::primitive_desc pd(desc, Attr(part_ops), plan_.engine_);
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
  dnnl::inner_product_forward::desc desc(dnnl::prop_kind::forward_inference, AnyDesc(in_dims),
                                         AnyDesc(w_dims), bias_md, AnyDesc(out_dims));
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

int ExecutionPlan::Builder::Eltwise(dnnl::algorithm alg, float alpha, float beta, int in) {
  const memory::desc& md = plan_.values_[in].md;
  dnnl::eltwise_forward::desc desc(dnnl::prop_kind::forward_inference, alg, md, alpha, beta);
  dnnl::eltwise_forward::primitive_desc pd(desc, Attr(), plan_.engine_);
  const int out = CanOverwrite(in) ? NewValue(md, plan_.values_[in].buffer) : NewValue(md);
  Step& step = AddStep(dnnl::eltwise_forward(pd), pd.scratchpad_desc().get_size());
  step.value_args = {{DNNL_ARG_SRC, in}, {DNNL_ARG_DST, out}};
  return out;
}

// out = a (op) b, where b is either a value (b_value >= 0) or a fixed memory (per-channel operand).
int ExecutionPlan::Builder::Binary(dnnl::algorithm alg, int a, int b_value,
                                   const memory& b_memory) {
  const memory::desc md = plan_.values_[a].md;  // a copy: Reordered() may grow values_
  int b = b_value;
  if (b >= 0) b = Reordered(b, md);
  dnnl::binary::desc desc(alg, md, b >= 0 ? plan_.values_[b].md : b_memory.get_desc(), md);
  dnnl::binary::primitive_desc pd(desc, Attr(), plan_.engine_);
  const int out = CanOverwrite(a) ? NewValue(md, plan_.values_[a].buffer) : NewValue(md);
  Step& step = AddStep(dnnl::binary(pd), pd.scratchpad_desc().get_size());
  step.value_args = {{DNNL_ARG_SRC_0, a}, {DNNL_ARG_DST, out}};
  if (b >= 0) {
    step.value_args.push_back({DNNL_ARG_SRC_1, b});
    if (b != b_value) ReleaseLater(b);
  } else {
    step.args[DNNL_ARG_SRC_1] = b_memory;
  }
  return out;
}

int ExecutionPlan::Builder::Layer(int node_index, const std::vector<int>& inputs,
                                  const dnnl::post_ops& fused) {
  const LayerDef& node = graph_.nodes[node_index];
  const Dims out_dims = WithBatch(graph_.shapes[node_index], batch_);
  switch (node.type) {
    case LayerType::kConvolution:
      return Convolution(node, inputs[0], out_dims, fused);
    case LayerType::kInnerProduct:
      return InnerProduct(node, inputs[0], out_dims, fused);
    case LayerType::kPooling:
      return Pooling(node, inputs[0], out_dims);
    case LayerType::kReLU:
      return Eltwise(dnnl::algorithm::eltwise_relu,
                     std::get<ReLUParams>(node.params).negative_slope, 0.0f, inputs[0]);
    case LayerType::kClip: {
      const auto& p = std::get<ClipParams>(node.params);
      return Eltwise(dnnl::algorithm::eltwise_clip, p.min, p.max, inputs[0]);
    }
    case LayerType::kLRN: {
      const auto& p = std::get<LRNParams>(node.params);
      const memory::desc& md = plan_.values_[inputs[0]].md;
      dnnl::lrn_forward::desc desc(dnnl::prop_kind::forward_inference,
                                   dnnl::algorithm::lrn_across_channels, md, p.local_size, p.alpha,
                                   p.beta, p.k);
      dnnl::lrn_forward::primitive_desc pd(desc, Attr(), plan_.engine_);
      const int out = NewValue(pd.dst_desc());
      Step& step = AddStep(dnnl::lrn_forward(pd), pd.scratchpad_desc().get_size());
      step.value_args = {{DNNL_ARG_SRC, inputs[0]}, {DNNL_ARG_DST, out}};
      return out;
    }
    case LayerType::kFlatten:
    case LayerType::kReshape: {
      // A reshape is free on plain (C order) data: the new value aliases the buffer.
      int src = plan_.values_[inputs[0]].buffer < 0 ? -1 : Plain(inputs[0]);
      if (src < 0) {  // never alias the caller's input: copy it
        src = NewValue(plan_.values_[inputs[0]].md);
        AddRefs(src, 1);
        dnnl::reorder::primitive_desc pd(plan_.engine_, plan_.values_[inputs[0]].md, plan_.engine_,
                                         plan_.values_[src].md, Attr());
        AddStep(dnnl::reorder(pd), 0).value_args = {{DNNL_ARG_FROM, inputs[0]}, {DNNL_ARG_TO, src}};
      }
      const int out = NewValue(PlainDesc(out_dims), plan_.values_[src].buffer);
      if (src != inputs[0]) ReleaseLater(src);
      return out;
    }
    case LayerType::kConcat: {
      std::vector<memory::desc> mds;
      for (int v : inputs) mds.push_back(plan_.values_[v].md);
      int64_t axis = std::get<ConcatParams>(node.params).axis;
      if (axis < 0) axis += static_cast<int64_t>(out_dims.size());
      dnnl::concat::primitive_desc pd(static_cast<int>(axis), mds, plan_.engine_, Attr());
      const int out = NewValue(pd.dst_desc());
      Step& step = AddStep(dnnl::concat(pd), pd.scratchpad_desc().get_size());
      for (size_t i = 0; i < inputs.size(); ++i) {
        step.value_args.push_back({DNNL_ARG_MULTIPLE_SRC + static_cast<int>(i), inputs[i]});
      }
      step.value_args.push_back({DNNL_ARG_DST, out});
      return out;
    }
    case LayerType::kAdd: {
      int acc = inputs[0];
      for (size_t i = 1; i < inputs.size(); ++i) {
        const int next = Binary(dnnl::algorithm::binary_add, acc, inputs[i], memory());
        if (i > 1) ReleaseLater(acc);  // intermediate sums are read once
        if (i + 1 < inputs.size()) AddRefs(next, 1);
        acc = next;
      }
      return acc;
    }
    case LayerType::kChannelAffine: {
      const int64_t channels = out_dims[1];
      const memory::desc cmd = ChannelDesc(channels, out_dims.size());
      memory scale = WeightsMemory(plan_.engine_, stream_, node.blobs.at(0), cmd.dims(),
                                   PlainTag(out_dims.size()), cmd);
      memory shift = WeightsMemory(plan_.engine_, stream_, node.blobs.at(1), cmd.dims(),
                                   PlainTag(out_dims.size()), cmd);
      const int scaled = Binary(dnnl::algorithm::binary_mul, inputs[0], -1, scale);
      AddRefs(scaled, 1);
      const int out = Binary(dnnl::algorithm::binary_add, scaled, -1, shift);
      ReleaseLater(scaled);
      return out;
    }
    case LayerType::kSoftmax: {
      const auto& p = std::get<SoftmaxParams>(node.params);
      int64_t axis = p.axis < 0 ? p.axis + static_cast<int64_t>(out_dims.size()) : p.axis;
      const int plain = Plain(inputs[0]);
      memory::desc md = plan_.values_[plain].md;
      if (p.flatten_from_axis && axis + 1 < static_cast<int64_t>(out_dims.size())) {
        int64_t outer = 1, inner = 1;
        for (int64_t d = 0; d < static_cast<int64_t>(out_dims.size()); ++d) {
          (d < axis ? outer : inner) *= out_dims[d];
        }
        md = PlainDesc({outer, inner});
        axis = 1;
      }
      dnnl::softmax_forward::desc desc(dnnl::prop_kind::forward_inference, md,
                                       static_cast<int>(axis));
      dnnl::softmax_forward::primitive_desc pd(desc, Attr(), plan_.engine_);
      const int out = NewValue(PlainDesc(out_dims));
      // The view `md` and the value's layout describe the same bytes.
      const int src_view = NewValue(md, plan_.values_[plain].buffer);
      const int dst_view = NewValue(md, plan_.values_[out].buffer);
      Step& step = AddStep(dnnl::softmax_forward(pd), pd.scratchpad_desc().get_size());
      step.value_args = {{DNNL_ARG_SRC, src_view}, {DNNL_ARG_DST, dst_view}};
      if (plain != inputs[0]) ReleaseLater(plain);
      return out;
    }
    case LayerType::kPad: {
      const auto& p = std::get<PadParams>(node.params);
      if (out_dims.size() != 4 || p.pads[1] != 0 || p.pads[5] != 0 ||
          *std::min_element(p.pads.begin(), p.pads.end()) < 0) {
        throw Error("layer '" + node.name +
                    "': only non-negative spatial padding of 4-D "
                    "tensors is supported");
      }
      const int src = Plain(inputs[0]);
      const int out = NewValue(PlainDesc(out_dims));
      const Dims in_dims = plan_.values_[src].md.dims();
      plan_.steps_.push_back(Step{});
      Step& step = plan_.steps_.back();
      step.value_args = {{DNNL_ARG_FROM, src}, {DNNL_ARG_TO, out}};  // bound memories, read below
      const int64_t top = p.pads[2], left = p.pads[3];
      const float fill = p.value;
      step.custom = [in_dims, out_dims, top, left,
                     fill](std::unordered_map<int, dnnl::memory>& args) {
        const float* in = static_cast<const float*>(args.at(DNNL_ARG_FROM).get_data_handle());
        float* o = static_cast<float*>(args.at(DNNL_ARG_TO).get_data_handle());
        const int64_t planes = in_dims[0] * in_dims[1], h = in_dims[2], w = in_dims[3];
        const int64_t oh = out_dims[2], ow = out_dims[3];
        std::fill(o, o + planes * oh * ow, fill);
        for (int64_t c = 0; c < planes; ++c) {
          for (int64_t y = 0; y < h; ++y) {
            std::copy(in + (c * h + y) * w, in + (c * h + y + 1) * w,
                      o + (c * oh + y + top) * ow + left);
          }
        }
      };
      if (src != inputs[0]) ReleaseLater(src);
      return out;
    }
    case LayerType::kDropout:
    case LayerType::kIdentity:
      break;  // removed by BuildExecGraph
  }
  throw Error("layer '" + node.name + "' of type '" + node.source_type + "' cannot be executed");
}

void ExecutionPlan::Builder::Build(const std::vector<int>& output_nodes,
                                   const std::vector<int>& zeroing_nodes) {
  const int n = static_cast<int>(graph_.nodes.size());
  // Only the ancestors of the requested outputs are computed.
  std::vector<bool> needed(n, false);
  for (int o : output_nodes) {
    if (o >= 0) needed[o] = true;
  }
  for (int i = n - 1; i >= 0; --i) {
    if (!needed[i]) continue;
    for (const std::string& in : graph_.nodes[i].inputs) {
      const int p = graph_.InputNode(in);
      if (p >= 0) needed[p] = true;
    }
  }
  std::vector<int> uses(n + 1, 0);  // uses[i + 1]: readers of node i (index 0 = the input)
  std::vector<std::vector<int>> needed_consumers(n);
  for (int i = 0; i < n; ++i) {
    if (!needed[i]) continue;
    for (const std::string& in : graph_.nodes[i].inputs) {
      const int p = graph_.InputNode(in);
      ++uses[p + 1];
      if (p >= 0) needed_consumers[p].push_back(i);
    }
  }
  const std::set<int> outputs(output_nodes.begin(), output_nodes.end());
  const std::set<int> zeroed(zeroing_nodes.begin(), zeroing_nodes.end());

  // Concatenations along channels whose readers all work per part (convolutions of one group,
  // through pooling) are never copied into one tensor: a fire module's expand convolutions feed
  // the next squeeze convolution directly (memory-bound copies of the largest tensors saved).
  // A requested one is copied into the caller's output part by part; a filtered one must exist
  // whole.
  std::vector<int> readers_take_parts(n, -1);  // memo: -1 unknown, 0 no, 1 yes
  std::function<bool(int)> readers_take = [&](int i) {
    if (readers_take_parts[i] >= 0) return readers_take_parts[i] == 1;
    bool ok = !needed_consumers[i].empty();
    for (int c : needed_consumers[i]) {
      const LayerDef& reader = graph_.nodes[c];
      if (reader.type == LayerType::kConvolution) {
        ok = ok && std::get<ConvolutionParams>(reader.params).groups == 1;
      } else if (reader.type == LayerType::kPooling) {
        ok = ok && !outputs.count(c) && !zeroed.count(c) && readers_take(c);
      } else {
        ok = false;
      }
    }
    readers_take_parts[i] = ok ? 1 : 0;
    return ok;
  };
  auto kept_in_parts = [&](int i) {
    const LayerDef& node = graph_.nodes[i];
    if (zeroed.count(i) || graph_.shapes[i].size() != 4) return false;
    if (node.type == LayerType::kConcat) {
      const int64_t axis = std::get<ConcatParams>(node.params).axis;
      const bool only_requested = needed_consumers[i].empty() && outputs.count(i);
      return (axis == 1 || axis == -3) && (only_requested || readers_take(i));
    }
    return false;
  };
  std::vector<std::vector<Part>> parts_of(n + 1);  // index i + 1: node i kept in parts

  // Steps that copy a value into the caller's output buffer, or zero masked channels in place.
  auto emit_output = [&](int node, int value) {
    for (size_t k = 0; k < output_nodes.size(); ++k) {
      if (output_nodes[k] != node) continue;
      const memory::desc plain = PlainDesc(plan_.values_[value].md.dims());
      dnnl::reorder::primitive_desc pd(plan_.engine_, plan_.values_[value].md, plan_.engine_, plain,
                                       Attr());
      Step& step = AddStep(dnnl::reorder(pd), pd.scratchpad_desc().get_size());
      step.value_args = {{DNNL_ARG_FROM, value}};
      step.args[DNNL_ARG_TO] = plan_.output_memories_[k];
    }
  };
  // A requested concatenation kept in parts: each part copied into its channels of the output.
  auto emit_output_parts = [&](int node, const std::vector<Part>& parts) {
    for (size_t k = 0; k < output_nodes.size(); ++k) {
      if (output_nodes[k] != node) continue;
      const memory::desc whole = plan_.output_memories_[k].get_desc();
      int64_t offset = 0;
      for (const Part& part : parts) {
        const memory::desc slice =
            whole.submemory_desc(plan_.values_[part.value].md.dims(), {0, offset, 0, 0});
        offset += part.channels;
        dnnl::reorder::primitive_desc pd(plan_.engine_, plan_.values_[part.value].md, plan_.engine_,
                                         slice, Attr());
        plan_.output_views_.emplace_back(memory(slice, plan_.engine_, nullptr), k);
        Step& step = AddStep(dnnl::reorder(pd), pd.scratchpad_desc().get_size());
        step.value_args = {{DNNL_ARG_FROM, part.value}};
        step.args[DNNL_ARG_TO] = plan_.output_views_.back().first;
      }
    }
  };
  for (int o : output_nodes) {
    const Shape& s = o < 0 ? graph_.input_shape : graph_.shapes[o];
    plan_.output_memories_.emplace_back(PlainDesc(WithBatch(s, batch_)), plan_.engine_,
                                        static_cast<void*>(nullptr));
  }
  for (int z : zeroing_nodes) {
    plan_.mask_memories_.emplace_back(ChannelDesc(graph_.shapes[z][1], graph_.shapes[z].size()),
                                      plan_.engine_);
  }

  const Dims input_dims = WithBatch(graph_.input_shape, batch_);
  std::vector<int> value_of(n + 1, -1);  // value id of node i at index i + 1
  value_of[0] = NewValue(PlainDesc(input_dims), -1);
  emit_output(-1, value_of[0]);

  std::vector<bool> fused_away(n, false);
  for (int i = 0; i < n; ++i) {
    if (!needed[i] || fused_away[i]) continue;
    const LayerDef& node = graph_.nodes[i];
    std::vector<int> inputs;  // every value this node reads (each part of a split input)
    std::vector<Part> input_parts;
    for (const std::string& in : node.inputs) {
      const int p = graph_.InputNode(in) + 1;
      if (parts_of[p].empty()) {
        inputs.push_back(value_of[p]);
        const Dims& dims = plan_.values_[value_of[p]].md.dims();
        input_parts.push_back({value_of[p], dims.size() > 1 ? dims[1] : 0});
      } else {
        for (const Part& part : parts_of[p]) inputs.push_back(part.value);
        input_parts.insert(input_parts.end(), parts_of[p].begin(), parts_of[p].end());
      }
    }
    const bool split_input = inputs.size() > node.inputs.size();
    if (split_input && node.type != LayerType::kConvolution && node.type != LayerType::kPooling) {
      throw Error("internal: layer '" + node.name + "' reads a concatenation kept in parts");
    }
    // A concatenation kept in parts, or a pooling of one computed per part.
    if (kept_in_parts(i) || (split_input && node.type == LayerType::kPooling && !outputs.count(i) &&
                             !zeroed.count(i) && readers_take(i))) {
      std::vector<Part> parts = input_parts;
      if (node.type == LayerType::kPooling) {
        for (Part& part : parts) {
          Dims dims = WithBatch(graph_.shapes[i], batch_);
          dims[1] = part.channels;
          part.value = Pooling(node, part.value, dims);
          AddRefs(part.value, 1);
          for (int v : pending_release_) Release(v);
          pending_release_.clear();
        }
      }
      for (const Part& part : parts) AddRefs(part.value, uses[i + 1]);
      for (int v : inputs) Release(v);
      if (node.type == LayerType::kPooling) {
        for (const Part& part : parts) Release(part.value);  // the pin above
      }
      emit_output_parts(i, parts);
      parts_of[i + 1] = std::move(parts);
      continue;
    }

    // A ReLU/Clip that is the only reader of a convolution/inner product whose own output is not
    // wanted runs as a post-op of it.
    dnnl::post_ops fused;
    int result_node = i;
    if ((node.type == LayerType::kConvolution || node.type == LayerType::kInnerProduct) &&
        needed_consumers[i].size() == 1 && !outputs.count(i) && !zeroed.count(i)) {
      const int c = needed_consumers[i][0];
      if (FusedActivation(graph_.nodes[c], fused)) {
        fused_away[c] = true;
        result_node = c;
      }
    }
    int out = split_input
                  ? SplitConvolution(node, input_parts, WithBatch(graph_.shapes[i], batch_), fused)
                  : Layer(i, inputs, fused);
    AddRefs(out, 1);  // pinned while this node's steps are emitted
    for (int v : pending_release_) Release(v);
    pending_release_.clear();
    for (int v : inputs) Release(v);
    if (zeroed.count(result_node)) {
      const size_t k = std::find(zeroing_nodes.begin(), zeroing_nodes.end(), result_node) -
                       zeroing_nodes.begin();
      const int masked = Binary(dnnl::algorithm::binary_mul, out, -1, plan_.mask_memories_[k]);
      AddRefs(masked, 1);
      Release(out);
      out = masked;
    }
    value_of[result_node + 1] = out;
    emit_output(result_node, out);
    AddRefs(out, uses[result_node + 1]);
    Release(out);
  }

  // Allocate the buffers and bind every value to its memory.
  for (size_t bytes : buffer_sizes_) {
    plan_.buffers_.push_back(AllocateFloats(bytes));
    plan_.activation_bytes_ += bytes;
  }
  for (const Value& v : plan_.values_) {
    if (v.buffer < 0) {  // views of the caller's input get its address at every Run
      plan_.input_memories_.emplace_back(v.md, plan_.engine_, static_cast<void*>(nullptr));
      plan_.value_memories_.push_back(plan_.input_memories_.back());
    } else {
      plan_.value_memories_.emplace_back(v.md, plan_.engine_, plan_.buffers_[v.buffer].get());
    }
  }
  plan_.scratchpad_ =
      memory(PlainDesc({static_cast<int64_t>(scratchpad_bytes_ / 4 + 16)}), plan_.engine_);
  for (Step& step : plan_.steps_) {
    for (const auto& [arg, value] : step.value_args) step.args[arg] = plan_.value_memories_[value];
    if (step.primitive) step.args[DNNL_ARG_SCRATCHPAD] = plan_.scratchpad_;
  }
}

ExecutionPlan::ExecutionPlan(const ExecGraph& graph, int64_t batch,
                             const std::vector<int>& output_nodes,
                             const std::vector<int>& zeroing_nodes, const dnnl::engine& engine)
    : engine_(engine) {
  Builder(*this, graph, batch).Build(output_nodes, zeroing_nodes);
}

void ExecutionPlan::Run(dnnl::stream& stream, const float* input,
                        const std::vector<float*>& outputs,
                        const std::vector<std::vector<float>>& masks) {
  for (memory& m : input_memories_) m.set_data_handle(const_cast<float*>(input));
  for (size_t k = 0; k < outputs.size(); ++k) output_memories_[k].set_data_handle(outputs[k]);
  for (auto& [view, k] : output_views_) view.set_data_handle(outputs[k]);
  for (size_t k = 0; k < masks.size(); ++k) {
    std::memcpy(mask_memories_[k].get_data_handle(), masks[k].data(),
                masks[k].size() * sizeof(float));
  }
  for (Step& step : steps_) {
    if (step.custom) {
      stream.wait();
      step.custom(step.args);
    } else {
      step.primitive.execute(stream, step.args);
    }
  }
  stream.wait();
}

}  // namespace vprfilter::internal
