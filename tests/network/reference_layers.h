#pragma once

// Naive reference implementations of every LayerType over NCHW float tensors, written as the
// obvious loops (double accumulators) and independent of the engine and of InferOutputShape, so
// that the oneDNN engine can be checked against them.

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter::testing {

// weights: (O, I/groups, KH, KW); bias: (O) or nullptr.
Tensor RefConvolution(const Tensor& x, const ConvolutionParams& p, const Tensor& weights,
                      const Tensor* bias);
Tensor RefReLU(const Tensor& x, float negative_slope);
Tensor RefClip(const Tensor& x, float min, float max);
// Output size: floor, or ceil (Caffe / ONNX ceil_mode) dropping a last window that starts at or
// beyond H + pad_top. Average divisors: kExcludePadding = the window clipped to the input,
// kIncludePadding = the full kernel (kernel_h * kernel_w), kCaffe = the window clipped to
// [-pad, H + pad_bottom) (Caffe's pool_size), the sum always over the window clipped to the input.
Tensor RefPooling(const Tensor& x, const PoolingParams& p);
// One output position of a pooling layer: its input window clipped to the input, rows [h0, h1)
// x cols [w0, w1), and the divisor of average pooling.
struct RefPoolWindow {
  int64_t h0, h1, w0, w1;
  double divisor;
};
// The windows of every output position in row-major order for an h x w input; oh, ow: the
// output size.
std::vector<RefPoolWindow> RefPoolWindows(int64_t h, int64_t w, const PoolingParams& p, int64_t& oh,
                                          int64_t& ow);
// Across channels: y = x / (k + alpha / n * sum_{c-(n-1)/2 .. c-(n-1)/2+n-1} x^2)^beta.
Tensor RefLRN(const Tensor& x, const LRNParams& p);
// x of any rank is flattened from axis 1; weights (O, I), bias (O) or nullptr.
Tensor RefInnerProduct(const Tensor& x, const Tensor& weights, const Tensor* bias);
Tensor RefFlatten(const Tensor& x, int64_t axis);
// ONNX semantics (0 copies, -1 inferred); the batch dimension is always kept.
Tensor RefReshape(const Tensor& x, const Shape& target);
Tensor RefConcat(const std::vector<const Tensor*>& xs, int64_t axis);
Tensor RefAdd(const std::vector<const Tensor*>& xs);
Tensor RefSoftmax(const Tensor& x, const SoftmaxParams& p);
Tensor RefChannelAffine(const Tensor& x, const Tensor& scale, const Tensor& shift);
Tensor RefPad(const Tensor& x, const PadParams& p);

// One layer of a NetworkDef.
Tensor RefLayer(const LayerDef& layer, const std::vector<const Tensor*>& inputs);

// Sets the given channels (dim 1) of x to zero.
void RefZeroChannels(Tensor& x, const std::vector<int64_t>& channels);

// Runs `def` layer by layer with the reference implementation; the result maps every name (the
// input and every layer) to its output. Zeroings are applied to a layer's output right after it
// is computed, before any consumer reads it.
std::map<std::string, Tensor> RunReference(const NetworkDef& def, const Tensor& input,
                                           const std::vector<ChannelZeroing>& zeroings = {});

}  // namespace vprfilter::testing
