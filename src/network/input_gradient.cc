#include "vprfilter/network/input_gradient.h"

#include <cstring>
#include <functional>
#include <unordered_map>
#include <vector>

#include <dnnl.hpp>

#include "core/omp_threads.h"
#include "exec_graph.h"
#include "input_gradient_layers.h"
#include "layer_geometry.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using dnnl::memory;
using internal::AnyDesc;
using internal::Dims;
using internal::PlainDesc;
using internal::WithBatch;

using Op = internal::GradientOp;

// The layers whose oneDNN primitives take channels-last tensors: a network of these alone keeps
// every activation and gradient channels-last, so the pass needs no reorders between layers. Any
// other layer (the transformer and head family) works on the plain layout, and then so does the
// whole pass.
bool ChannelsLastLayer(LayerType type) {
  switch (type) {
    case LayerType::kConvolution:
    case LayerType::kReLU:
    case LayerType::kClip:
    case LayerType::kPooling:
    case LayerType::kLRN:
    case LayerType::kConcat:
    case LayerType::kAdd:
    case LayerType::kChannelAffine:
      return true;
    default:
      return false;
  }
}

// Adds `from` to `to` (same size, same layout).
std::function<void()> Accumulate(const memory& from, const memory& to) {
  return [from, to] {
    const float* a = static_cast<const float*>(from.get_data_handle());
    float* b = static_cast<float*>(to.get_data_handle());
    const int64_t n = static_cast<int64_t>(to.get_desc().get_size() / sizeof(float));
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < n; ++i) b[i] += a[i];
  };
}

}  // namespace

struct InputGradient::Impl {
  dnnl::engine engine{dnnl::engine::kind::cpu, 0};
  dnnl::stream stream{engine};
  int num_threads = 0;
  int64_t batch = 0;
  Shape input_shape, output_shape;
  // Value 0 is the input, value i + 1 the output of graph node i (empty if not needed).
  std::vector<memory> values, diffs;
  std::vector<int> contributions;     // per value: gradient terms its readers add
  std::vector<memory> zero_on_start;  // gradients summed from several terms
  std::vector<Op> forward, backward;
  int output_value = 0;
  bool has_forward = false;
  bool channels_last = true;  // else every tensor is in the plain layout

  memory::desc ActivationDesc(const Dims& dims) const {
    return channels_last ? memory::desc(dims, memory::data_type::f32, memory::format_tag::nhwc)
                         : PlainDesc(dims);
  }

  void Build(const internal::ExecGraph& graph, int output_node);
  // Appends the layer's forward op; returns its backward ops.
  std::vector<Op> AddLayer(const LayerDef& node, const std::vector<int>& in, int out);
  // Where the backward op of a reader writes its term of value u's gradient: u's gradient itself
  // when it is the only term, else a temporary added to it right after the op.
  memory GradientTarget(int u, std::vector<Op>& pending);
  void Run(std::vector<Op>& ops);
};

void InputGradient::Impl::Run(std::vector<Op>& ops) {
  for (Op& op : ops) {
    if (op.custom) {
      stream.wait();
      op.custom();
    } else {
      op.primitive.execute(stream, op.args);
    }
  }
  stream.wait();
}

memory InputGradient::Impl::GradientTarget(int u, std::vector<Op>& pending) {
  if (contributions[u] == 1) return diffs[u];
  memory term(diffs[u].get_desc(), engine);
  pending.push_back(Op{{}, {}, Accumulate(term, diffs[u]), {}});
  return term;
}

std::vector<Op> InputGradient::Impl::AddLayer(const LayerDef& node, const std::vector<int>& in,
                                              int out) {
  const Dims out_dims = values[out].get_desc().dims();
  // A constant has no input.
  const memory::desc src_md = in.empty() ? memory::desc() : values[in[0]].get_desc();
  const memory::desc dst_md = values[out].get_desc();
  const Dims in_dims = src_md.dims();
  std::vector<Op> group;    // this layer's backward ops
  std::vector<Op> pending;  // accumulations after this layer's backward op
  Op fwd, bwd;
  switch (node.type) {
    case LayerType::kConvolution: {
      const auto& p = std::get<ConvolutionParams>(node.params);
      const Dims w_dims = internal::ConvolutionWeightDims(p, in_dims[1]);
      const auto w_tag = p.groups > 1 ? memory::format_tag::goihw : memory::format_tag::oihw;
      const bool has_bias = p.has_bias && node.blobs.size() > 1;
      const memory::desc bias_md =
          has_bias ? memory::desc({p.out_channels}, memory::data_type::f32, memory::format_tag::a)
                   : memory::desc();
      const Dims strides{p.stride_h, p.stride_w}, dilates{p.dilation_h - 1, p.dilation_w - 1};
      const Dims pad_l{p.pad_top, p.pad_left}, pad_r{p.pad_bottom, p.pad_right};
      dnnl::convolution_forward::desc fd(
          dnnl::prop_kind::forward_training, dnnl::algorithm::convolution_direct, src_md,
          AnyDesc(w_dims), bias_md, dst_md, strides, dilates, pad_l, pad_r);
      dnnl::convolution_forward::primitive_desc fpd(fd, engine);
      fwd.primitive = dnnl::convolution_forward(fpd);
      fwd.args = {{DNNL_ARG_SRC, values[in[0]]},
                  {DNNL_ARG_WEIGHTS, internal::WeightsMemory(engine, stream, node.blobs.at(0),
                                                             w_dims, w_tag, fpd.weights_desc())},
                  {DNNL_ARG_DST, values[out]}};
      if (has_bias) {
        fwd.args[DNNL_ARG_BIAS] = internal::WeightsMemory(
            engine, stream, node.blobs[1], {p.out_channels}, memory::format_tag::a, bias_md);
      }
      dnnl::convolution_backward_data::desc bd(dnnl::algorithm::convolution_direct, src_md,
                                               AnyDesc(w_dims), dst_md, strides, dilates, pad_l,
                                               pad_r);
      dnnl::convolution_backward_data::primitive_desc bpd(bd, engine, fpd);
      bwd.primitive = dnnl::convolution_backward_data(bpd);
      bwd.args = {
          {DNNL_ARG_DIFF_DST, diffs[out]},
          {DNNL_ARG_WEIGHTS, bpd.weights_desc() == fpd.weights_desc()
                                 ? fwd.args.at(DNNL_ARG_WEIGHTS)
                                 : internal::WeightsMemory(engine, stream, node.blobs.at(0), w_dims,
                                                           w_tag, bpd.weights_desc())},
          {DNNL_ARG_DIFF_SRC, GradientTarget(in[0], pending)}};
      break;
    }
    case LayerType::kReLU:
    case LayerType::kClip: {
      dnnl::algorithm alg = dnnl::algorithm::eltwise_relu;
      float alpha = 0, beta = 0;
      if (node.type == LayerType::kReLU) {
        alpha = std::get<ReLUParams>(node.params).negative_slope;
      } else {
        alg = dnnl::algorithm::eltwise_clip;
        alpha = std::get<ClipParams>(node.params).min;
        beta = std::get<ClipParams>(node.params).max;
      }
      dnnl::eltwise_forward::desc fd(dnnl::prop_kind::forward_training, alg, src_md, alpha, beta);
      dnnl::eltwise_forward::primitive_desc fpd(fd, engine);
      fwd.primitive = dnnl::eltwise_forward(fpd);
      fwd.args = {{DNNL_ARG_SRC, values[in[0]]}, {DNNL_ARG_DST, values[out]}};
      dnnl::eltwise_backward::desc bd(alg, dst_md, src_md, alpha, beta);
      dnnl::eltwise_backward::primitive_desc bpd(bd, engine, fpd);
      bwd.primitive = dnnl::eltwise_backward(bpd);
      bwd.args = {{DNNL_ARG_SRC, values[in[0]]},
                  {DNNL_ARG_DIFF_DST, diffs[out]},
                  {DNNL_ARG_DIFF_SRC, GradientTarget(in[0], pending)}};
      break;
    }
    case LayerType::kPooling: {
      const internal::PoolingWindow w =
          internal::PoolingGeometry(std::get<PoolingParams>(node.params), in_dims, out_dims);
      if (w.caffe_border) {
        throw Error("InputGradient: layer '" + node.name +
                    "' (Caffe average pooling whose windows reach into the ceil-rounded border) "
                    "has no gradient here");
      }
      dnnl::pooling_forward::desc fd(dnnl::prop_kind::forward_training, w.algorithm, src_md, dst_md,
                                     w.strides, w.kernel, w.pad_l, w.pad_r);
      dnnl::pooling_forward::primitive_desc fpd(fd, engine);
      fwd.primitive = dnnl::pooling_forward(fpd);
      fwd.args = {{DNNL_ARG_SRC, values[in[0]]}, {DNNL_ARG_DST, values[out]}};
      dnnl::pooling_backward::desc bd(w.algorithm, src_md, dst_md, w.strides, w.kernel, w.pad_l,
                                      w.pad_r);
      dnnl::pooling_backward::primitive_desc bpd(bd, engine, fpd);
      bwd.primitive = dnnl::pooling_backward(bpd);
      bwd.args = {{DNNL_ARG_DIFF_DST, diffs[out]},
                  {DNNL_ARG_DIFF_SRC, GradientTarget(in[0], pending)}};
      if (fpd.workspace_desc().get_size() > 0) {  // max pooling: the arg-max positions
        memory workspace(fpd.workspace_desc(), engine);
        fwd.args[DNNL_ARG_WORKSPACE] = bwd.args[DNNL_ARG_WORKSPACE] = workspace;
      }
      break;
    }
    case LayerType::kLRN: {
      const auto& p = std::get<LRNParams>(node.params);
      dnnl::lrn_forward::desc fd(dnnl::prop_kind::forward_training,
                                 dnnl::algorithm::lrn_across_channels, src_md, p.local_size,
                                 p.alpha, p.beta, p.k);
      dnnl::lrn_forward::primitive_desc fpd(fd, engine);
      fwd.primitive = dnnl::lrn_forward(fpd);
      fwd.args = {{DNNL_ARG_SRC, values[in[0]]}, {DNNL_ARG_DST, values[out]}};
      dnnl::lrn_backward::desc bd(dnnl::algorithm::lrn_across_channels, src_md, dst_md,
                                  p.local_size, p.alpha, p.beta, p.k);
      dnnl::lrn_backward::primitive_desc bpd(bd, engine, fpd);
      bwd.primitive = dnnl::lrn_backward(bpd);
      bwd.args = {{DNNL_ARG_SRC, values[in[0]]},
                  {DNNL_ARG_DIFF_DST, diffs[out]},
                  {DNNL_ARG_DIFF_SRC, GradientTarget(in[0], pending)}};
      if (fpd.workspace_desc().get_size() > 0) {
        memory workspace(fpd.workspace_desc(), engine);
        fwd.args[DNNL_ARG_WORKSPACE] = bwd.args[DNNL_ARG_WORKSPACE] = workspace;
      }
      break;
    }
    case LayerType::kConcat: {
      int64_t axis = std::get<ConcatParams>(node.params).axis;
      if (axis < 0) axis += static_cast<int64_t>(out_dims.size());
      std::vector<memory::desc> srcs;
      for (int u : in) srcs.push_back(values[u].get_desc());
      dnnl::concat::primitive_desc pd(dst_md, static_cast<int>(axis), srcs, engine);
      fwd.primitive = dnnl::concat(pd);
      for (size_t i = 0; i < in.size(); ++i) {
        fwd.args[DNNL_ARG_MULTIPLE_SRC + static_cast<int>(i)] = values[in[i]];
      }
      fwd.args[DNNL_ARG_DST] = values[out];
      forward.push_back(std::move(fwd));
      // Each input's gradient is its slice of the output's gradient.
      Dims offsets(out_dims.size(), 0);
      for (int u : in) {
        const Dims part = values[u].get_desc().dims();
        const memory::desc slice = dst_md.submemory_desc(part, offsets);
        offsets[axis] += part[axis];
        const memory from(slice, engine, diffs[out].get_data_handle());
        const memory to = GradientTarget(u, pending);
        group.push_back(
            Op{dnnl::reorder(from, to), {{DNNL_ARG_FROM, from}, {DNNL_ARG_TO, to}}, {}, {}});
      }
      group.insert(group.end(), pending.begin(), pending.end());
      return group;
    }
    case LayerType::kAdd: {
      std::vector<memory::desc> srcs;
      for (int u : in) srcs.push_back(values[u].get_desc());
      dnnl::sum::primitive_desc pd(dst_md, std::vector<float>(in.size(), 1.0f), srcs, engine);
      fwd.primitive = dnnl::sum(pd);
      for (size_t i = 0; i < in.size(); ++i) {
        fwd.args[DNNL_ARG_MULTIPLE_SRC + static_cast<int>(i)] = values[in[i]];
      }
      fwd.args[DNNL_ARG_DST] = values[out];
      forward.push_back(std::move(fwd));
      // Every input's gradient is the output's.
      for (int u : in) {
        const memory to = GradientTarget(u, pending);
        group.push_back(Op{dnnl::reorder(diffs[out], to),
                           {{DNNL_ARG_FROM, diffs[out]}, {DNNL_ARG_TO, to}},
                           {},
                           {}});
      }
      group.insert(group.end(), pending.begin(), pending.end());
      return group;
    }
    case LayerType::kChannelAffine: {
      const Tensor scale = node.blobs.at(0), shift = node.blobs.at(1);
      const int64_t channels = out_dims[1];
      const int64_t spatial = internal::PlainStrides(out_dims)[1];  // positions per channel map
      const int64_t count = out_dims[0] * channels * spatial;
      const memory x = values[in[0]], y = values[out], dy = diffs[out];
      const memory dx = GradientTarget(in[0], pending);
      // Channels-last: channel i % C; plain: (i / positions) % C.
      const int64_t run = channels_last ? 1 : spatial;
      fwd.custom = [=] {
        const float* a = static_cast<const float*>(x.get_data_handle());
        float* b = static_cast<float*>(y.get_data_handle());
#pragma omp parallel for schedule(static)
        for (int64_t i = 0; i < count; ++i) {
          const int64_t c = (i / run) % channels;
          b[i] = scale.data()[c] * a[i] + shift.data()[c];
        }
      };
      bwd.custom = [=] {
        const float* a = static_cast<const float*>(dy.get_data_handle());
        float* b = static_cast<float*>(dx.get_data_handle());
#pragma omp parallel for schedule(static)
        for (int64_t i = 0; i < count; ++i) b[i] = scale.data()[(i / run) % channels] * a[i];
      };
      break;
    }
    default: {
      internal::GradientLayerIo io;
      for (int u : in) io.in.push_back(values[u]);
      io.out = values[out];
      io.out_diff = diffs[out];
      io.in_diff = [&](size_t i) { return GradientTarget(in.at(i), pending); };
      if (!internal::AddTransformerGradientLayer(engine, node, io, forward, group)) {
        throw Error("InputGradient: layer '" + node.name + "' of kind " + LayerTypeName(node.type) +
                    " ('" + node.source_type + "') has no gradient here");
      }
      group.insert(group.end(), pending.begin(), pending.end());
      return group;
    }
  }
  forward.push_back(std::move(fwd));
  group.push_back(std::move(bwd));
  group.insert(group.end(), pending.begin(), pending.end());
  return group;
}

void InputGradient::Impl::Build(const internal::ExecGraph& graph, int output_node) {
  const size_t count = graph.nodes.size() + 1;
  std::vector<bool> needed(count, false);
  std::vector<std::vector<int>> inputs(count);
  auto value_of = [&](const std::string& name) { return graph.InputNode(name) + 1; };
  needed[output_node + 1] = true;
  for (int n = output_node; n >= 0; --n) {
    if (!needed[n + 1]) continue;
    for (const std::string& name : graph.nodes[n].inputs) {
      inputs[n + 1].push_back(value_of(name));
      needed[inputs[n + 1].back()] = true;
    }
  }
  values.resize(count);
  diffs.resize(count);
  contributions.assign(count, 0);
  channels_last = input_shape.size() == 4;
  for (size_t v = 1; v < count; ++v) {
    if (needed[v] &&
        (!ChannelsLastLayer(graph.nodes[v - 1].type) || graph.shapes[v - 1].size() != 4)) {
      channels_last = false;
    }
  }
  for (size_t v = 0; v < count; ++v) {
    if (!needed[v]) continue;
    const Shape shape = v == 0 ? input_shape : graph.shapes[v - 1];
    const memory::desc md = ActivationDesc(WithBatch(shape, batch));
    values[v] = memory(md, engine);
    diffs[v] = memory(md, engine);
    for (int u : inputs[v]) ++contributions[u];
  }
  for (size_t v = 0; v < count; ++v) {
    if (needed[v] && contributions[v] > 1) zero_on_start.push_back(diffs[v]);
  }
  std::vector<std::vector<Op>> layers;
  for (size_t v = 1; v < count; ++v) {
    if (needed[v]) layers.push_back(AddLayer(graph.nodes[v - 1], inputs[v], static_cast<int>(v)));
  }
  // The backward pass visits the layers in reverse: a gradient is complete before it is read.
  for (auto it = layers.rbegin(); it != layers.rend(); ++it) {
    backward.insert(backward.end(), it->begin(), it->end());
  }
}

InputGradient::InputGradient(const NetworkDef& def, const std::string& output, int64_t batch,
                             int num_threads)
    : impl_(std::make_unique<Impl>()) {
  if (batch < 1) throw Error("InputGradient(batch) must be >= 1, got " + std::to_string(batch));
  const internal::ScopedOmpThreads threads(num_threads);
  const internal::ExecGraph graph = internal::BuildExecGraph(def);
  const int output_node = graph.Resolve(output);
  impl_->num_threads = num_threads;
  impl_->batch = batch;
  impl_->input_shape = def.input_shape;
  impl_->input_shape[0] = batch;
  impl_->output_value = output_node + 1;
  impl_->output_shape = output_node < 0 ? impl_->input_shape : graph.shapes[output_node];
  impl_->output_shape[0] = batch;
  impl_->Build(graph, output_node);
}

InputGradient::~InputGradient() = default;
InputGradient::InputGradient(InputGradient&&) noexcept = default;
InputGradient& InputGradient::operator=(InputGradient&&) noexcept = default;

int64_t InputGradient::batch() const { return impl_->batch; }
Shape InputGradient::input_shape() const { return impl_->input_shape; }
Shape InputGradient::output_shape() const { return impl_->output_shape; }

Tensor InputGradient::Forward(const Tensor& input) {
  Impl& m = *impl_;
  if (input.shape() != m.input_shape) {
    throw Error("InputGradient::Forward(input) must be " + ShapeToString(m.input_shape) + ", got " +
                ShapeToString(input.shape()));
  }
  const internal::ScopedOmpThreads threads(m.num_threads);
  const Dims in_dims(m.input_shape.begin(), m.input_shape.end());
  memory plain_in(PlainDesc(in_dims), m.engine, const_cast<float*>(input.data()));
  dnnl::reorder(plain_in, m.values[0]).execute(m.stream, plain_in, m.values[0]);
  m.Run(m.forward);
  Tensor output(m.output_shape);
  const Dims out_dims(m.output_shape.begin(), m.output_shape.end());
  memory plain_out(PlainDesc(out_dims), m.engine, output.data());
  dnnl::reorder(m.values[m.output_value], plain_out)
      .execute(m.stream, m.values[m.output_value], plain_out);
  m.stream.wait();
  m.has_forward = true;
  return output;
}

Tensor InputGradient::Backward(const Tensor& output_gradient) {
  Impl& m = *impl_;
  if (!m.has_forward) throw Error("InputGradient::Backward needs a Forward first");
  if (output_gradient.shape() != m.output_shape) {
    throw Error("InputGradient::Backward(output_gradient) must be " +
                ShapeToString(m.output_shape) + ", got " + ShapeToString(output_gradient.shape()));
  }
  const internal::ScopedOmpThreads threads(m.num_threads);
  for (memory& d : m.zero_on_start) {
    std::memset(d.get_data_handle(), 0, d.get_desc().get_size());
  }
  const Dims out_dims(m.output_shape.begin(), m.output_shape.end());
  memory plain_out(PlainDesc(out_dims), m.engine, const_cast<float*>(output_gradient.data()));
  dnnl::reorder(plain_out, m.diffs[m.output_value])
      .execute(m.stream, plain_out, m.diffs[m.output_value]);
  m.Run(m.backward);
  Tensor input_gradient(m.input_shape);
  const Dims in_dims(m.input_shape.begin(), m.input_shape.end());
  memory plain_in(PlainDesc(in_dims), m.engine, input_gradient.data());
  dnnl::reorder(m.diffs[0], plain_in).execute(m.stream, m.diffs[0], plain_in);
  m.stream.wait();
  return input_gradient;
}

}  // namespace vprfilter
