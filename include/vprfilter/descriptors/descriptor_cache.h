#pragma once

#include <string>
#include <vector>

#include "vprfilter/core/callbacks.h"
#include "vprfilter/descriptors/image_describer.h"

namespace vprfilter {

// Where descriptors are kept between runs, so that the second run of the same experiment reuses
// them. An entry is keyed by the model's weights hash, the extraction layer, the filter (layer and
// removed channels), the preprocessing, and each image file (absolute path, size, mtime).
struct DescriptorCacheOptions {
  std::string dir;      // default (empty): ${XDG_CACHE_HOME:-$HOME/.cache}/vprfilter
  bool enabled = true;  // false: nothing is read or written
  // Entries ignored (corrupt, wrong shape) or not written, or the cache not usable: the
  // descriptors are computed all the same.
  WarningCallback warning;
};

// ${XDG_CACHE_HOME:-$HOME/.cache}/vprfilter
std::string DefaultDescriptorCacheDir();

// DescribeImages with the cache: images whose descriptors are cached are not run through the
// network; the others are described and stored (atomically). `model_key` identifies the weights
// (e.g. their SHA-256). Cache files never go into the image folders.
Tensor DescribeImagesCached(Network& network, const PreprocessOptions& preprocessing,
                            const std::vector<std::string>& images,
                            const DescribeImagesOptions& options, const std::string& model_key,
                            const DescriptorCacheOptions& cache,
                            const ProgressCallback& progress = {});

}  // namespace vprfilter
