#pragma once

// Naive reference input gradients (backward passes of the data) of the layer types
// InputGradient handles, written as the obvious loops over NCHW tensors (double accumulators),
// independent of oneDNN, so that InputGradient and the calibration's gradient screen can be
// checked against them.

#include <string>
#include <vector>

#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter::testing {

// d f / d inputs[i] of one layer, from its inputs and d f / d output. Max pooling passes each
// window's gradient to the window's first maximum (row-major).
std::vector<Tensor> RefLayerGradient(const LayerDef& layer,
                                     const std::vector<const Tensor*>& inputs,
                                     const Tensor& output_gradient);

// d f / d input of `def` from d f / d (the tensor named `output`), at `input`: the reference
// forward pass, then the layers in reverse, summing the terms of tensors read several times.
Tensor RunReferenceGradient(const NetworkDef& def, const Tensor& input, const std::string& output,
                            const Tensor& output_gradient);

}  // namespace vprfilter::testing
