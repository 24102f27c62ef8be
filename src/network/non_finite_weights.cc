#include "vprfilter/network/non_finite_weights.h"

#include <algorithm>
#include <cmath>

namespace vprfilter {
namespace {

// The blob order documented per LayerType in network_def.h.
const char* BlobRole(LayerType type, size_t index) {
  switch (type) {
    case LayerType::kConvolution:
    case LayerType::kInnerProduct:
      return index == 0 ? "weights" : index == 1 ? "bias" : "blob";
    case LayerType::kChannelAffine:
      return index == 0 ? "scale" : index == 1 ? "shift" : "blob";
    default:
      return "blob";
  }
}

}  // namespace

std::vector<NonFiniteBlob> FindNonFiniteWeights(const NetworkDef& def, int layer_count) {
  const size_t layers =
      layer_count < 0 ? def.layers.size() : std::min(def.layers.size(), size_t(layer_count));
  std::vector<NonFiniteBlob> found;
  for (size_t l = 0; l < layers; ++l) {
    const LayerDef& layer = def.layers[l];
    for (size_t b = 0; b < layer.blobs.size(); ++b) {
      NonFiniteBlob blob;
      for (float v : layer.blobs[b].values()) {
        blob.nan_count += std::isnan(v) ? 1 : 0;
        blob.inf_count += std::isinf(v) ? 1 : 0;
      }
      if (blob.nan_count == 0 && blob.inf_count == 0) continue;
      blob.layer = layer.name;
      blob.layer_type = layer.source_type;
      blob.blob = static_cast<int>(b);
      blob.role = BlobRole(layer.type, b);
      blob.size = layer.blobs[b].size();
      found.push_back(std::move(blob));
    }
  }
  return found;
}

std::string DescribeNonFiniteBlob(const NonFiniteBlob& blob) {
  return "layer '" + blob.layer + "' (" + blob.layer_type + ") blob " + std::to_string(blob.blob) +
         " (" + blob.role + "): " + std::to_string(blob.nan_count) + " NaN and " +
         std::to_string(blob.inf_count) + " infinite of " + std::to_string(blob.size) + " values";
}

}  // namespace vprfilter
