#pragma once

// Internal: JPEG decoding at reduced size by libjpeg's DCT scaling, for PreprocessOptions::
// fast_decode.

#include <cstdint>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter::internal {

// Width and height from a JPEG file's frame header (SOF marker); nullopt if the file is not a
// JPEG or its header cannot be parsed (the caller then decodes it in full).
std::optional<cv::Size> JpegImageSize(const std::string& path);

// Width and height from a PNG file's IHDR chunk; nullopt if the file is not a PNG.
std::optional<cv::Size> PngImageSize(const std::string& path);

// The most pixels an image file may declare: 2^28 (16384 x 16384, 768 MiB decoded as BGR).
// Image folders come from anywhere; a header claiming 100000 x 100000 must be refused before the
// decoder allocates. Formats other than JPEG and PNG rely on OpenCV's own limit
// (CV_IO_MAX_IMAGE_PIXELS, default 2^30), which makes the decode fail.
inline constexpr int64_t kMaxImagePixels = int64_t{1} << 28;

// Throws Error naming the file and the size its JPEG or PNG header declares when that is more
// than kMaxImagePixels; does nothing for other files (or headers it cannot parse).
void CheckImageSize(const std::string& path);

// The largest of 8, 4, 2 dividing every crop value such that a `size` image decoded at 1 / factor
// and cropped by crop / factor is still at least width x height; 1 if none.
int ReducedDecodeFactor(const cv::Size& size, const PreprocessOptions& options);

// Decodes `path` for `options`: at reduced size when fast_decode allows it, with `options`'
// crop scaled to the decoded size in `crop`; else in full, crop unchanged.
cv::Mat ReadImageForInput(const std::string& path, const PreprocessOptions& options, Crop& crop);

}  // namespace vprfilter::internal
