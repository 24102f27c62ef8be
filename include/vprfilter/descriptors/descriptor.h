#pragma once

#include <cstdint>
#include <string>

#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network.h"
#include "vprfilter/network/token_layout.h"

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
// A token tensor N x T x C (a vision transformer block) is described as the C x rows x cols maps
// of its patch tokens on the patch grid (TokenGrid; the prefix tokens are not part of it).

// Where the patch tokens of a token tensor N x T x C are: the first prefix_tokens tokens (class,
// registers) are skipped, the next rows x cols are the patch grid in row-major order. Empty (rows
// 0, the default) for layers that are not token tensors.
struct TokenGrid {
  int64_t prefix_tokens = 0;
  int64_t rows = 0, cols = 0;
  bool empty() const { return rows == 0; }
};

// The patch grid of `layer`'s output: empty unless the output is a token tensor (rank 3), else
// rows = H / patch_size, cols = W / patch_size of the network input N x C x H x W. Error naming
// the layer, its shape and the token layout when a token layer has no token layout, or when
// T - prefix_tokens != rows x cols.
TokenGrid DescriptorTokenGrid(const Network& network, const std::string& layer,
                              const TokenLayout& tokens);

// Length D of one image's descriptor for a layer output shape including the batch dimension
// (N x C x H x W -> 5C, N x C or N x C x 1 x 1 -> C; N x T x C with `grid` -> 5C, or C for a 1 x 1
// grid). Error for other ranks, empty maps, or a token tensor whose T does not fit `grid`.
int64_t DescriptorLength(const Shape& layer_shape, const TokenGrid& grid = {});

// N x D float32 descriptors of a layer output (N x C x H x W, N x C, or N x T x C with `grid`).
Tensor ComputeDescriptors(const Tensor& layer_output, const TokenGrid& grid = {});

// As ComputeDescriptors, writing the N x D values into `out` (caller-sized:
// N * DescriptorLength(layer_output.shape(), grid) floats). Avoids an allocation per batch.
void ComputeDescriptorsInto(const Tensor& layer_output, float* out, const TokenGrid& grid = {});

// The gradient with respect to `layer_output` of a function of its descriptors, from the
// function's gradient with respect to the descriptors (N x D): each region's maximum passes its
// gradient to its position (the region's first maximum in row-major order when several are
// equal); a fully connected output takes the descriptor gradient as it is. The gradient-screened
// calibration search uses it to start the backward pass at the extraction layer.
// For a token tensor (with `grid`) the prefix tokens get zero gradient.
Tensor DescriptorGradient(const Tensor& layer_output, const Tensor& descriptor_gradient,
                          const TokenGrid& grid = {});

}  // namespace vprfilter
