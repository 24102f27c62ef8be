// The transformer and head layers of a plan: matrix products (weights or two activations, batch
// dimensions broadcast) and layer normalisation.

#include <cstring>

#include "plan_builder.h"
#include "vprfilter/core/error.h"

namespace vprfilter::internal {

memory ExecutionPlan::Builder::ConstantMemory(const LayerDef& node, const Tensor& value,
                                              size_t rank, bool batch_aligned) {
  const Dims dims = PaddedDims(Dims(value.shape().begin(), value.shape().end()), rank);
  if (batch_aligned && static_cast<size_t>(value.rank()) == rank && dims[0] != 1 &&
      dims[0] != batch_) {
    throw Error("layer '" + node.name + "' (" + node.source_type + "): its constant of shape " +
                ShapeToString(value.shape()) + " was exported for a batch of " +
                std::to_string(dims[0]) + " and does not broadcast over a batch of " +
                std::to_string(batch_));
  }
  memory m(PlainDesc(dims), plan_.engine_);
  std::memcpy(m.get_data_handle(), value.data(), static_cast<size_t>(value.size()) * sizeof(float));
  return m;
}

int ExecutionPlan::Builder::MatMul(const LayerDef& node, const std::vector<int>& inputs,
                                   const Dims& out_dims, const dnnl::post_ops& ops) {
  const bool constant_right = inputs.size() == 1;
  // The activations in plain layout and, in bf16, converted by the same reorder (the f32 value
  // stays for its other readers).
  const int a = Reordered(inputs[0], ProductDesc(PlainDesc(plan_.values_[inputs[0]].md.dims())));
  memory::desc a_md = plan_.values_[a].md;
  Dims c_dims = out_dims;
  // Tokens times one weight matrix: one product of all rows (batch x tokens) instead of a batch
  // of products, which the GEMM kernels tile better.
  const bool collapse = constant_right && node.blobs.at(0).rank() == 2 && out_dims.size() > 2;
  if (collapse) {
    const Dims dims = a_md.dims();
    int64_t rows = 1;
    for (size_t d = 0; d + 1 < dims.size(); ++d) rows *= dims[d];
    a_md = ProductDesc(PlainDesc({rows, dims.back()}));
    c_dims = {rows, out_dims.back()};
  }
  const size_t rank = c_dims.size();
  const int64_t n = c_dims[rank - 1];
  const bool has_bias = std::get<MatMulParams>(node.params).has_bias;
  const memory::desc bias_md = has_bias ? PlainDesc(PaddedDims({n}, rank)) : memory::desc();
  int b = -1;
  memory::desc b_md;
  if (constant_right) {
    // A constant right-hand side takes the layout the primitive prefers, reordered once below.
    const Tensor& w = node.blobs.at(0);
    b_md = ProductAny(PaddedDims(Dims(w.shape().begin(), w.shape().end()), rank));
  } else {
    const int plain_b =
        Reordered(inputs[1], ProductDesc(PlainDesc(plan_.values_[inputs[1]].md.dims())));
    b_md = ProductDesc(PlainDesc(PaddedDims(plan_.values_[plain_b].md.dims(), rank)));
    b = View(plain_b, b_md);
    if (plain_b != inputs[1]) ReleaseLater(plain_b);
  }
  dnnl::matmul::desc desc(a_md, b_md, bias_md, PlainDesc(c_dims));
  dnnl::matmul::primitive_desc pd(desc, Attr(ops), plan_.engine_);
  const int out = NewValue(PlainDesc(out_dims));
  Step& step = AddStep(dnnl::matmul(pd), pd.scratchpad_desc().get_size());
  step.value_args = {{DNNL_ARG_SRC, collapse ? View(a, a_md) : a},
                     {DNNL_ARG_DST, collapse ? View(out, PlainDesc(c_dims)) : out}};
  if (constant_right) {
    memory plain = ConstantMemory(node, node.blobs[0], rank, /*batch_aligned=*/!collapse);
    memory weights(pd.weights_desc(), plan_.engine_);
    dnnl::reorder(plain, weights).execute(stream_, plain, weights);
    stream_.wait();
    step.args[DNNL_ARG_WEIGHTS] = weights;
  } else {
    step.value_args.push_back({DNNL_ARG_WEIGHTS, b});
  }
  if (has_bias) {
    step.args[DNNL_ARG_BIAS] = ConstantMemory(node, node.blobs.at(constant_right ? 1 : 0), rank);
  }
  if (a != inputs[0]) ReleaseLater(a);
  return out;
}

int ExecutionPlan::Builder::LayerNorm(const LayerDef& node, int in, const Dims& out_dims) {
  const auto& p = std::get<LayerNormParams>(node.params);
  const int64_t rank = static_cast<int64_t>(out_dims.size());
  const int64_t axis = p.axis < 0 ? p.axis + rank : p.axis;
  // oneDNN normalises over the last dimension: the dims from `axis` on are viewed as one.
  Dims view_dims(out_dims.begin(), out_dims.begin() + axis);
  int64_t inner = 1;
  for (int64_t d = axis; d < rank; ++d) inner *= out_dims[d];
  view_dims.push_back(inner);
  const memory::desc view = PlainDesc(view_dims);
  const int src = Plain(in);
  const int out = NewValue(PlainDesc(out_dims));
  dnnl::layer_normalization_forward::desc desc(
      dnnl::prop_kind::forward_inference, view, p.epsilon,
      dnnl::normalization_flags::use_scale | dnnl::normalization_flags::use_shift);
  dnnl::layer_normalization_forward::primitive_desc pd(desc, Attr(), plan_.engine_);
  Step& step = AddStep(dnnl::layer_normalization_forward(pd), pd.scratchpad_desc().get_size());
  step.value_args = {{DNNL_ARG_SRC, View(src, view)}, {DNNL_ARG_DST, View(out, view)}};
  step.args[DNNL_ARG_SCALE] = ConstantMemory(node, node.blobs.at(0), 1, false);
  step.args[DNNL_ARG_SHIFT] = ConstantMemory(node, node.blobs.at(1), 1, false);
  if (src != in) ReleaseLater(src);
  return out;
}

}  // namespace vprfilter::internal
