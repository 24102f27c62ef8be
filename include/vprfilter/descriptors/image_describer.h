#pragma once

#include <functional>
#include <string>
#include <vector>

#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network.h"
#include "vprfilter/network/token_layout.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {

// What DescribeImages takes besides the network, the preprocessing and the images.
struct DescribeImagesOptions {
  std::string layer;                     // extraction layer (required)
  int batch_size = 16;                   // images per forward pass (>= 1)
  std::vector<ChannelZeroing> zeroings;  // the feature-map filter applied, if any
  // The model's token layout (Model::token_layout): a token-tensor layer is described over its
  // patch grid (descriptor.h). Not needed for other layers.
  TokenLayout token_layout{};

  // Error naming the field for options DescribeImages rejects (batch_size < 1, no layer).
  void Check() const;
};

// Called after every batch with the number of images described so far.
using ProgressCallback = std::function<void(size_t done)>;

// The whole describe path: decode, preprocess, forward (in batches) and descriptor. Returns
// N x D descriptors in the order of `images`. Decoding of a batch runs on all cores, then the
// forward pass does; the two are not overlapped so they do not compete for the cores.
Tensor DescribeImages(Network& network, const PreprocessOptions& preprocessing,
                      const std::vector<std::string>& images, const DescribeImagesOptions& options,
                      const ProgressCallback& progress = {});

}  // namespace vprfilter
