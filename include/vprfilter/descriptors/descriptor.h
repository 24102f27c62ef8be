#pragma once

#include <cstdint>

#include "vprfilter/core/tensor.h"

namespace vprfilter {

// The place descriptor of method.md section 2, computed from one extraction layer's output.
//
// For a conv output N x C x H x W (H x W > 1): per channel, the maxima of five regions, the whole
// map and four overlapping quadrants with h2 = ceil(H/2), w2 = ceil(W/2):
//   TL rows [0, h2)    x cols [0, w2)      TR rows [0, h2)    x cols [w2-1, W)
//   BL rows [h2-1, H)  x cols [0, w2)      BR rows [h2-1, H)  x cols [w2-1, W)
// laid out channel-major [whole_0, TL_0, TR_0, BL_0, BR_0, whole_1, ...] (length 5C, no
// normalisation). For even H the split is lopsided (H = 4: rows 0..1 and 1..3), as the authors
// defined it. For N x C (fully connected) or N x C x 1 x 1 the descriptor is the raw C values.

// Length D of one image's descriptor for a layer output shape including the batch dimension
// (N x C x H x W -> 5C, N x C or N x C x 1 x 1 -> C). Error for other ranks or empty maps.
int64_t DescriptorLength(const Shape& layer_shape);

// N x D float32 descriptors of a layer output (N x C x H x W or N x C).
Tensor ComputeDescriptors(const Tensor& layer_output);

// As ComputeDescriptors, writing the N x D values into `out` (caller-sized:
// N * DescriptorLength(layer_output.shape()) floats). Avoids an allocation per batch.
void ComputeDescriptorsInto(const Tensor& layer_output, float* out);

// The gradient with respect to `layer_output` of a function of its descriptors, from the
// function's gradient with respect to the descriptors (N x D): each region's maximum passes its
// gradient to its position (the region's first maximum in row-major order when several are
// equal); a fully connected output takes the descriptor gradient as it is. The gradient-screened
// calibration search uses it to start the backward pass at the extraction layer.
Tensor DescriptorGradient(const Tensor& layer_output, const Tensor& descriptor_gradient);

}  // namespace vprfilter
