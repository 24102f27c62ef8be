#pragma once

// Internal: JPEG decoding at reduced size by libjpeg's DCT scaling, for PreprocessOptions::
// fast_decode.

#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter::internal {

// Width and height from a JPEG file's frame header (SOF marker); nullopt if the file is not a
// JPEG or its header cannot be parsed (the caller then decodes it in full).
std::optional<cv::Size> JpegImageSize(const std::string& path);

// The largest of 8, 4, 2 dividing every crop value such that a `size` image decoded at 1 / factor
// and cropped by crop / factor is still at least width x height; 1 if none.
int ReducedDecodeFactor(const cv::Size& size, const PreprocessOptions& options);

// Decodes `path` for `options`: at reduced size when fast_decode allows it, with `options`'
// crop scaled to the decoded size in `crop`; else in full, crop unchanged.
cv::Mat ReadImageForInput(const std::string& path, const PreprocessOptions& options, Crop& crop);

}  // namespace vprfilter::internal
