#include "layer_geometry.h"

#include <algorithm>
#include <cstring>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {

dnnl::memory::format_tag PlainTag(size_t rank) {
  switch (rank) {
    case 1:
      return dnnl::memory::format_tag::a;
    case 2:
      return dnnl::memory::format_tag::ab;
    case 3:
      return dnnl::memory::format_tag::abc;
    case 4:
      return dnnl::memory::format_tag::abcd;
    case 5:
      return dnnl::memory::format_tag::abcde;
    default:
      throw Error("tensors of rank " + std::to_string(rank) + " are not supported");
  }
}

dnnl::memory::desc PlainDesc(const Dims& dims) {
  if (dims.size() >= 1 && dims.size() <= 5) {
    return dnnl::memory::desc(dims, dnnl::memory::data_type::f32, PlainTag(dims.size()));
  }
  if (dims.empty() || dims.size() > DNNL_MAX_NDIMS) {
    throw Error("tensors of rank " + std::to_string(dims.size()) + " are not supported (1 to " +
                std::to_string(DNNL_MAX_NDIMS) + ")");
  }
  return dnnl::memory::desc(dims, dnnl::memory::data_type::f32, PlainStrides(dims));
}

Dims PaddedDims(const Dims& dims, size_t rank) {
  Dims out(rank - std::min(rank, dims.size()), 1);
  out.insert(out.end(), dims.begin(), dims.end());
  return out;
}

Dims PlainStrides(const Dims& dims) {
  Dims strides(dims.size(), 1);
  for (size_t d = dims.size(); d-- > 1;) strides[d - 1] = strides[d] * dims[d];
  return strides;
}

dnnl::memory::desc AnyDesc(const Dims& dims) {
  return dnnl::memory::desc(dims, dnnl::memory::data_type::f32, dnnl::memory::format_tag::any);
}

Dims WithBatch(const Shape& shape, int64_t batch) {
  Dims dims(shape.begin(), shape.end());
  dims[0] = batch;
  return dims;
}

PoolingWindow PoolingGeometry(const PoolingParams& p, const Dims& in_dims, const Dims& out_dims) {
  PoolingWindow w;
  w.kernel = {p.kernel_h, p.kernel_w};
  w.strides = {p.stride_h, p.stride_w};
  w.pad_l = {p.pad_top, p.pad_left};
  w.pad_r = {p.pad_bottom, p.pad_right};
  if (p.global) {
    w.kernel = {in_dims[2], in_dims[3]};
    w.strides = {1, 1};
    w.pad_l = w.pad_r = {0, 0};
  }
  bool extended = false;
  for (int d = 0; d < 2; ++d) {
    const int64_t needed =
        (out_dims[2 + d] - 1) * w.strides[d] + w.kernel[d] - in_dims[2 + d] - w.pad_l[d];
    if (needed > w.pad_r[d]) extended = true;
    w.pad_r[d] = needed;
  }
  if (p.method == PoolMethod::kAverage) {
    const bool padded = w.pad_l[0] || w.pad_l[1] || p.pad_bottom || p.pad_right;
    using Divisor = PoolingParams::AverageDivisor;
    bool include = p.divisor == Divisor::kIncludePadding;
    if (p.divisor == Divisor::kCaffe) {
      // Caffe divides by the window clipped to the explicitly padded input.
      include = padded;
      w.caffe_border = padded && extended;  // the ceil-rounded border must not count
    }
    w.algorithm = include ? dnnl::algorithm::pooling_avg_include_padding
                          : dnnl::algorithm::pooling_avg_exclude_padding;
  }
  return w;
}

Dims ConvolutionWeightDims(const ConvolutionParams& p, int64_t in_channels) {
  if (p.groups > 1) {
    return {p.groups, p.out_channels / p.groups, in_channels / p.groups, p.kernel_h, p.kernel_w};
  }
  return {p.out_channels, in_channels, p.kernel_h, p.kernel_w};
}

dnnl::memory WeightsMemory(const dnnl::engine& engine, dnnl::stream& stream, const Tensor& tensor,
                           const Dims& dims, dnnl::memory::format_tag plain_tag,
                           const dnnl::memory::desc& wanted) {
  const dnnl::memory::desc plain(dims, dnnl::memory::data_type::f32, plain_tag);
  dnnl::memory src(plain, engine, const_cast<float*>(tensor.data()));
  dnnl::memory dst(wanted, engine);
  if (plain == wanted) {
    std::memcpy(dst.get_data_handle(), tensor.data(), wanted.get_size());
    return dst;
  }
  dnnl::reorder(src, dst).execute(stream, src, dst);
  stream.wait();
  return dst;
}

}  // namespace vprfilter::internal
