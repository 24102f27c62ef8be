#pragma once

// SeqSLAM's raw-pixel descriptor, as the original OpenSeqSLAM MATLAB code computes it
// (doPreprocessing.m, patchNormalize.m, defaultParameters.m; docs/seqslam_pixels.md): grey
// level (MATLAB rgb2gray), downsampling (MATLAB imresize, lanczos3) and patch normalisation, every
// step on uint8 images as in MATLAB. Descriptors of this kind are compared by the mean of absolute
// differences (DistanceKind::kSad), not by cosine distance.

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vprfilter/core/tensor.h"
#include "vprfilter/descriptors/image_describer.h"

namespace vprfilter {

// What a descriptor is made of: a CNN layer (the paper's five-region descriptor, descriptor.h) or
// SeqSLAM's normalised pixels.
enum class DescriptorKind { kCnn, kSeqSlamPixels };
// "cnn" | "seqslam-pixels".
const char* ToString(DescriptorKind kind);
// The inverse; Error naming the text otherwise.
DescriptorKind DescriptorKindFromString(const std::string& text);

struct PixelDescriptorOptions {
  // Downsampled size, W x H: the original's params.downsample.size = [32 64] (rows, columns),
  // method 'lanczos3'. An image already of this size is left as it is (what the original's
  // default DO_RESIZE = 0 does with its 64 x 32 Nordland thumbnails).
  int width = 64;
  int height = 32;
  // Side of the square patches normalised to mean 127 and unit std (the original's
  // params.normalization.sideLength, mode 1). Pixels right of the last whole patch column or below
  // the last whole patch row keep their grey value, as in the original.
  int patch_size = 8;

  // Error naming the field for width or height < 1 or patch_size < 2 (a 1-pixel patch is
  // constant, so every pixel would become 0).
  void Check() const;
  // One line for logs and protocols: "seqslam-pixels 64x32 patch 8".
  std::string Describe() const;
};

// MATLAB's rgb2gray of an 8-bit BGR image: round(0.298936021293775 R + 0.587043074451121 G +
// 0.114020904255103 B) (half away from zero). A 1-channel image is returned as it is; of a
// 4-channel one the alpha is ignored. Error for other depths or channel counts.
cv::Mat MatlabGray(const cv::Mat& image);

// MATLAB's imresize(gray, [height width], 'lanczos3') of a CV_8UC1 image (the version of 2013 that
// OpenSeqSLAM ran on): antialiasing kernel when shrinking, edges replicated, the dimension with
// the smaller scale first (rows on a tie), each pass rounded to uint8 (half up, saturated).
cv::Mat MatlabResizeLanczos3(const cv::Mat& gray, int width, int height);

// patchNormalize.m (mode 1) in place on a CV_8UC1 image: every whole patch_size x patch_size
// patch p becomes uint8(127 + round((p - mean(p)) / std(p))), std with the n - 1 denominator. A
// constant patch gives 0 / 0 = NaN, which uint8() turns into 0: the whole patch becomes 0.
void PatchNormalize(cv::Mat& gray, int patch_size);

// Length of one descriptor: width * height.
int64_t PixelDescriptorLength(const PixelDescriptorOptions& options);

// The descriptor of one decoded 8-bit image (BGR, grey or BGRA): grey level, resize, patch
// normalisation, then the width * height values (0..255) row by row into `out`. (The original
// stores them column by column; SAD does not depend on the order.)
void ComputePixelDescriptor(const cv::Mat& image, const PixelDescriptorOptions& options,
                            float* out);

// N x (width * height) descriptors of image files, in order; decoded and processed in parallel
// (OpenMP, `num_threads` threads, 0 = the caller's default). `progress` receives the number of
// images done (in chunks). Error naming the first file (in list order) that cannot be read.
Tensor DescribePixelFiles(const std::vector<std::string>& paths,
                          const PixelDescriptorOptions& options,
                          const ProgressCallback& progress = {}, int num_threads = 0);

}  // namespace vprfilter
