#include "vprfilter/descriptors/image_describer.h"

#include <algorithm>

#include "vprfilter/core/error.h"
#include "vprfilter/descriptors/descriptor.h"

namespace vprfilter {

void DescribeImagesOptions::Check() const {
  if (layer.empty()) throw Error("DescribeImagesOptions::layer is required");
  if (batch_size < 1) {
    throw Error("DescribeImagesOptions::batch_size must be >= 1, got " +
                std::to_string(batch_size));
  }
}

Tensor DescribeImages(Network& network, const PreprocessOptions& preprocessing,
                      const std::vector<std::string>& images, const DescribeImagesOptions& options,
                      const ProgressCallback& progress) {
  options.Check();
  if (images.empty()) throw Error("no images to describe");
  const Shape input = network.input_shape();
  if (input[1] != preprocessing.height || input[2] != preprocessing.width) {
    throw Error("preprocessing size " + std::to_string(preprocessing.width) + "x" +
                std::to_string(preprocessing.height) + " does not match the model input " +
                std::to_string(input[2]) + "x" + std::to_string(input[1]) + " (W x H)");
  }
  const TokenGrid grid = DescriptorTokenGrid(network, options.layer, options.token_layout);
  const int64_t length = DescriptorLength(network.OutputShape(options.layer), grid);
  Tensor descriptors({static_cast<int64_t>(images.size()), length});
  for (size_t start = 0; start < images.size(); start += options.batch_size) {
    const size_t end = std::min(images.size(), start + options.batch_size);
    const std::vector<std::string> batch(images.begin() + start, images.begin() + end);
    const Tensor pixels = LoadBatch(batch, preprocessing);
    const std::vector<Tensor> out = network.Forward(pixels, {options.layer}, options.zeroings);
    ComputeDescriptorsInto(out[0], descriptors.data() + start * length, grid);
    if (progress) progress(end);
  }
  return descriptors;
}

}  // namespace vprfilter
