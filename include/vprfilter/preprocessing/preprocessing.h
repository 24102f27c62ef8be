#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vprfilter/core/tensor.h"

namespace vprfilter {

enum class ResizeMethod {
  kLanczos,  // cv::INTER_LANCZOS4: the paper's choice (the authors used MATLAB lanczos3)
  kLinear,   // cv::INTER_LINEAR: what cv::dnn::blobFromImage does
  kArea,     // cv::INTER_AREA
};
ResizeMethod ParseResizeMethod(const std::string& name);  // "lanczos" | "linear" | "area"
const char* ResizeMethodName(ResizeMethod method);

enum class ChannelOrder { kBGR, kRGB };
const char* ToString(ChannelOrder order);  // "bgr" | "rgb", as the toolkit writes it
// The one reader of a channel order (model cards, describer records, Python, pixel formats):
// "bgr" or "rgb" in any case (model cards write "BGR"). Error naming `what` and the text else.
ChannelOrder ChannelOrderFromString(const std::string& text, const std::string& what);

struct Crop {
  int top = 0, bottom = 0, left = 0, right = 0;  // pixels removed from each side of the original
  bool operator==(const Crop&) const = default;
};
Crop ParseCrop(const std::string& text);  // "T,B,L,R"

// An image size written "WxH" (the network input size, seqslam-pixels' downsampled size).
struct ImageSize {
  int width = 0, height = 0;
};
// Two positive integers joined by 'x' ("227x227"); Error naming `what` (the field, flag or
// argument) and the expected form otherwise.
ImageSize ParseImageSize(const std::string& text, const std::string& what);

// How an image becomes network input:
//   crop -> resize to width x height -> channel order -> value = (pixel - mean) * scale / std
// with pixels in 0..255 (OpenCV blobFromImage's convention). mean and std are per channel in the
// network's input channel order.
struct PreprocessOptions {
  int width = 0;                                 // network input width (required)
  int height = 0;                                // network input height (required)
  Crop crop;                                     // default: no crop
  ResizeMethod resize = ResizeMethod::kLanczos;  // default: lanczos, as in the paper
  ChannelOrder channel_order = ChannelOrder::kBGR;
  std::vector<float> mean = {0, 0, 0};  // default 0
  float scale = 1.0f;                   // default 1
  std::vector<float> std = {1, 1, 1};   // default 1
  // JPEG files read by LoadBatch: decode at 1/2, 1/4 or 1/8 of the size by libjpeg's DCT
  // scaling (OpenCV's IMREAD_REDUCED_COLOR_*), the largest factor that still leaves the cropped
  // image at least width x height and divides the crop; then resize as usual. Faster, and not the
  // same pixels as a full decode (default false; method.md section 1, "Fast decoding").
  bool fast_decode = false;

  std::string Describe() const;  // one line for logs and cache keys
};

// Decodes an image file (Error naming the file if it cannot be read or decoded).
cv::Mat ReadImage(const std::string& path);

// Writes one preprocessed image (3 x height x width floats) to `out`. `bgr` is a decoded 8-bit
// 3-channel BGR image (grey or 4-channel images are converted). Error if the crop leaves nothing.
void PreprocessImage(const cv::Mat& bgr, const PreprocessOptions& options, float* out);

// Reads and preprocesses the images into one N x 3 x H x W batch (images decoded in parallel with
// OpenMP; JPEG files at reduced size with options.fast_decode). Error naming the first file (in
// list order) that cannot be read or preprocessed.
Tensor LoadBatch(const std::vector<std::string>& paths, const PreprocessOptions& options);

// Per-channel means of a mean image, in the file's channel order (a Caffe mean image is BGR, as
// is HybridNet's). Accepted:
//   .npy: a 1-D array of 3 values (the means themselves); a 3-D array whose first dimension is 3
//         (C x H x W, checked first) or whose last dimension is 3 (H x W x C), averaged over H x W;
//   .binaryproto: a Caffe BlobProto (C x H x W), via ReadBinaryprotoChannelMeans.
// Error naming the file if the extension or the array shape is anything else.
std::vector<float> ReadChannelMeans(const std::string& path);

}  // namespace vprfilter
