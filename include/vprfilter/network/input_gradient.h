#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter {

// The gradient of a scalar function of a network's output with respect to the network's input:
// the backward pass of the data (no weight gradients), by oneDNN's backward primitives, for one
// batch size. Forward keeps what Backward needs: every layer's input, max pooling's arg-max
// positions and LRN's normalisers. The network is simplified as `Network` simplifies it (batch
// norm folded into convolutions, Dropout / Identity as aliases, zero Pad into the convolution).
//
// Layers with a gradient: Convolution (grouped, strided, dilated, padded), ReLU (also leaky),
// Clip, Pooling (max; average except Caffe's divisor on a ceil-rounded border), LRN (across
// channels), Concat (any axis), Add and ChannelAffine on 4-D tensors (channels-last when the
// network has no other layers), and on tensors of any rank the transformer and head layers:
// MatMul (with a constant or between two activations, batch dims broadcast), InnerProduct,
// LayerNorm, Softmax, Unary (every UnaryOp), Binary (every BinaryOp, numpy broadcasting; a tie of
// max / min passes the gradient to the left operand), Transpose, Reshape, Flatten, Slice, Reduce
// (every ReduceOp; max to the first maximum), Pad (constant) and Constant (no gradient). Anything
// else between the input and the output is an error naming the layer and its kind.
//
// The calibration's gradient-screened search builds one on the layers between the filter layer
// and the extraction layer (method.md, "Gradient-screened search").
class InputGradient {
 public:
  // `def`'s input is the input of the gradient; `output` a tensor of `def` computed from it.
  // num_threads: as NetworkOptions::num_threads (0 = the caller's OpenMP setting).
  InputGradient(const NetworkDef& def, const std::string& output, int64_t batch,
                int num_threads = 0);
  ~InputGradient();
  InputGradient(InputGradient&&) noexcept;
  InputGradient& operator=(InputGradient&&) noexcept;

  int64_t batch() const;
  Shape input_shape() const;   // batch included
  Shape output_shape() const;  // batch included

  // The output (C order) for `input` (input_shape(), C order); remembers the pass for Backward.
  Tensor Forward(const Tensor& input);
  // d f / d input (input_shape()) at the last Forward's input, for output_gradient =
  // d f / d output (output_shape()). Error before any Forward.
  Tensor Backward(const Tensor& output_gradient);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vprfilter
