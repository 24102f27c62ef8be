#pragma once

// Internal: how a layer's parameters map onto oneDNN's descriptor arguments, shared by the
// forward plans and the gradient pass so that both compute the same layer.

#include <dnnl.hpp>

#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter::internal {

using Dims = dnnl::memory::dims;

// The plain (C order) format tag of a tensor of `rank` 1 to 5; Error otherwise.
dnnl::memory::format_tag PlainTag(size_t rank);
// f32 descriptors: plain C order (any rank oneDNN takes), or any layout (the primitive chooses).
dnnl::memory::desc PlainDesc(const Dims& dims);
// The strides of plain C order.
Dims PlainStrides(const Dims& dims);
// `dims` with leading 1s up to `rank` (numpy aligns operands at their last dimension).
Dims PaddedDims(const Dims& dims, size_t rank);
dnnl::memory::desc AnyDesc(const Dims& dims);
// A per-image shape (batch 1) with the batch dimension set to `batch`.
Dims WithBatch(const Shape& shape, int64_t batch);

// A pooling layer as oneDNN computes it for the given input and output sizes (NCHW dims).
struct PoolingWindow {
  Dims kernel, strides, pad_l, pad_r;
  dnnl::algorithm algorithm = dnnl::algorithm::pooling_max;
  // Caffe's average pooling with windows reaching into the ceil-rounded border: oneDNN divides
  // them by the full kernel, Caffe by their part inside [-pad, size + pad_end); the forward plan
  // rescales those outputs afterwards.
  bool caffe_border = false;
};
// pad_r is extended where our (possibly ceil-rounded) output size needs more than oneDNN's floor
// formula gives.
PoolingWindow PoolingGeometry(const PoolingParams& p, const Dims& in_dims, const Dims& out_dims);

// Weight dims of a convolution with `in_channels` inputs: OIHW, or GOIHW when grouped.
Dims ConvolutionWeightDims(const ConvolutionParams& p, int64_t in_channels);

// A weight tensor (C order, `dims` in `plain_tag`) copied into a new memory of the layout
// `wanted` that a primitive chose.
dnnl::memory WeightsMemory(const dnnl::engine& engine, dnnl::stream& stream, const Tensor& tensor,
                           const Dims& dims, dnnl::memory::format_tag plain_tag,
                           const dnnl::memory::desc& wanted);

}  // namespace vprfilter::internal
