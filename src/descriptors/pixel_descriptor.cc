#include "vprfilter/descriptors/pixel_descriptor.h"

#include <omp.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <numbers>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "vprfilter/core/error.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {
namespace {

// MATLAB's lanczos3 kernel, eps terms included (imresize.m).
double Lanczos3(double x) {
  constexpr double pi = std::numbers::pi;
  if (!(std::abs(x) < 3)) return 0.0;
  return (std::sin(pi * x) * std::sin(pi * x / 3) + DBL_EPSILON) /
         ((pi * pi) * (x * x) / 3 + DBL_EPSILON);
}

// imresize.m's contributions(): for each output pixel the input indices (0-based, clamped: edges
// replicated) and their normalised weights.
struct Contributions {
  int taps = 0;
  std::vector<int> indices;     // out_length x taps
  std::vector<double> weights;  // out_length x taps
};

Contributions Contribute(int in_length, int out_length) {
  const double scale = static_cast<double>(out_length) / in_length;
  const bool antialias = scale < 1;
  const double width = antialias ? 6.0 / scale : 6.0;
  Contributions c;
  c.taps = static_cast<int>(std::ceil(width)) + 2;
  c.indices.resize(static_cast<size_t>(out_length) * c.taps);
  c.weights.resize(c.indices.size());
  for (int x = 1; x <= out_length; ++x) {
    const double u = x / scale + 0.5 * (1 - 1 / scale);
    const double left = std::floor(u - width / 2);
    double sum = 0;
    for (int k = 0; k < c.taps; ++k) {
      const double index = left + k;
      const double w = antialias ? scale * Lanczos3(scale * (u - index)) : Lanczos3(u - index);
      c.weights[(x - 1) * c.taps + k] = w;
      c.indices[(x - 1) * c.taps + k] =
          static_cast<int>(std::min<double>(std::max<double>(1, index), in_length)) - 1;
      sum += w;
    }
    for (int k = 0; k < c.taps; ++k) c.weights[(x - 1) * c.taps + k] /= sum;
  }
  return c;
}

uint8_t ToUint8(double v) {
  return static_cast<uint8_t>(std::clamp(std::floor(v + 0.5), 0.0, 255.0));
}

// One pass of imresizemex along rows (dim 1: changes the height) or columns (dim 2).
cv::Mat ResizeAlong(const cv::Mat& in, bool rows, int out_length) {
  const int in_length = rows ? in.rows : in.cols;
  const Contributions c = Contribute(in_length, out_length);
  cv::Mat out(rows ? out_length : in.rows, rows ? in.cols : out_length, CV_8UC1);
  for (int r = 0; r < out.rows; ++r) {
    for (int col = 0; col < out.cols; ++col) {
      const int i = rows ? r : col;  // output index along the resized dimension
      double sum = 0;
      for (int k = 0; k < c.taps; ++k) {
        const int j = c.indices[i * c.taps + k];
        sum += c.weights[i * c.taps + k] * (rows ? in.at<uint8_t>(j, col) : in.at<uint8_t>(r, j));
      }
      out.at<uint8_t>(r, col) = ToUint8(sum);
    }
  }
  return out;
}

}  // namespace

const char* ToString(DescriptorKind kind) {
  return kind == DescriptorKind::kSeqSlamPixels ? "seqslam-pixels" : "cnn";
}

DescriptorKind DescriptorKindFromString(const std::string& text) {
  if (text == "cnn") return DescriptorKind::kCnn;
  if (text == "seqslam-pixels") return DescriptorKind::kSeqSlamPixels;
  throw Error("descriptor kind '" + text + "': expected cnn or seqslam-pixels");
}

void PixelDescriptorOptions::Check() const {
  if (width < 1 || height < 1) {
    throw Error(fmt::format(
        "PixelDescriptorOptions::width and PixelDescriptorOptions::height must be >= 1, got {}x{}",
        width, height));
  }
  if (patch_size < 2) {
    throw Error(fmt::format("PixelDescriptorOptions::patch_size must be >= 2, got {}", patch_size));
  }
}

std::string PixelDescriptorOptions::Describe() const {
  return fmt::format("seqslam-pixels {}x{} patch {}", width, height, patch_size);
}

cv::Mat MatlabGray(const cv::Mat& image) {
  if (image.empty()) throw Error("grey level: empty image");
  if (image.depth() != CV_8U) throw Error("grey level: expected an 8-bit image");
  if (image.channels() == 1) return image;
  if (image.channels() != 3 && image.channels() != 4) {
    throw Error(fmt::format("grey level: expected 1, 3 or 4 channels, got {}", image.channels()));
  }
  cv::Mat gray(image.rows, image.cols, CV_8UC1);
  const int step = image.channels();
  for (int r = 0; r < image.rows; ++r) {
    const uint8_t* p = image.ptr<uint8_t>(r);
    uint8_t* g = gray.ptr<uint8_t>(r);
    for (int c = 0; c < image.cols; ++c, p += step) {
      // OpenCV's order is B, G, R; MATLAB sums R, G, B in this order.
      const double y =
          0.298936021293775 * p[2] + 0.587043074451121 * p[1] + 0.114020904255103 * p[0];
      g[c] = ToUint8(y);
    }
  }
  return gray;
}

cv::Mat MatlabResizeLanczos3(const cv::Mat& gray, int width, int height) {
  if (gray.empty() || gray.type() != CV_8UC1) throw Error("resize: expected a CV_8UC1 image");
  if (width < 1 || height < 1) throw Error("resize: output size must be positive");
  const double row_scale = static_cast<double>(height) / gray.rows;
  const double col_scale = static_cast<double>(width) / gray.cols;
  // imresize.m: sort(scale) is stable, so rows go first unless the columns shrink more.
  if (col_scale < row_scale) return ResizeAlong(ResizeAlong(gray, false, width), true, height);
  return ResizeAlong(ResizeAlong(gray, true, height), false, width);
}

void PatchNormalize(cv::Mat& gray, int patch_size) {
  if (gray.type() != CV_8UC1) throw Error("patch normalisation: expected a CV_8UC1 image");
  if (patch_size < 1) throw Error("patch normalisation: patch size must be >= 1");
  const int s = patch_size;
  const double n = static_cast<double>(s) * s;
  std::vector<double> p(static_cast<size_t>(s) * s);
  for (int r0 = 0; r0 + s <= gray.rows; r0 += s) {
    for (int c0 = 0; c0 + s <= gray.cols; c0 += s) {
      // Column by column, as MATLAB's p(:) orders them for mean() and std().
      double sum = 0;
      for (int c = 0; c < s; ++c) {
        for (int r = 0; r < s; ++r) {
          p[c * s + r] = gray.at<uint8_t>(r0 + r, c0 + c);
          sum += p[c * s + r];
        }
      }
      const double mean = sum / n;
      double squares = 0;
      for (const double v : p) squares += (v - mean) * (v - mean);
      const double std = std::sqrt(squares / (n - 1));
      for (int c = 0; c < s; ++c) {
        for (int r = 0; r < s; ++r) {
          const double z = (p[c * s + r] - mean) / std;  // NaN for a constant patch
          // uint8(NaN) is 0 in MATLAB; otherwise 127 + round(z), saturated.
          gray.at<uint8_t>(r0 + r, c0 + c) = std::isnan(z) ? 0 : ToUint8(127 + std::round(z));
        }
      }
    }
  }
}

int64_t PixelDescriptorLength(const PixelDescriptorOptions& options) {
  options.Check();
  return static_cast<int64_t>(options.width) * options.height;
}

void ComputePixelDescriptor(const cv::Mat& image, const PixelDescriptorOptions& options,
                            float* out) {
  options.Check();
  cv::Mat gray = MatlabGray(image);
  // imresize to the same size gives the image back (the neighbours' weights are ~1e-17).
  if (gray.cols != options.width || gray.rows != options.height) {
    gray = MatlabResizeLanczos3(gray, options.width, options.height);
  } else if (gray.data == image.data) {
    gray = gray.clone();  // normalised in place below: never the caller's pixels
  }
  PatchNormalize(gray, options.patch_size);
  for (int r = 0; r < gray.rows; ++r) {
    const uint8_t* g = gray.ptr<uint8_t>(r);
    for (int c = 0; c < gray.cols; ++c) out[static_cast<int64_t>(r) * gray.cols + c] = g[c];
  }
}

Tensor DescribePixelFiles(const std::vector<std::string>& paths,
                          const PixelDescriptorOptions& options, const ProgressCallback& progress,
                          int num_threads) {
  const int64_t length = PixelDescriptorLength(options);
  if (paths.empty()) throw Error("no images to describe");
  const int64_t n = static_cast<int64_t>(paths.size());
  Tensor descriptors({n, length});
  const int threads = num_threads > 0 ? num_threads : omp_get_max_threads();
  std::vector<std::string> errors(n);
  // Progress in chunks: the loop itself cannot call back from its threads.
  constexpr int64_t kChunk = 256;
  for (int64_t start = 0; start < n; start += kChunk) {
    const int64_t end = std::min(n, start + kChunk);
#pragma omp parallel for schedule(dynamic, 8) num_threads(threads)
    for (int64_t i = start; i < end; ++i) {
      try {
        ComputePixelDescriptor(ReadImage(paths[i]), options, descriptors.data() + i * length);
      } catch (const std::exception& e) {
        errors[i] = e.what();
      }
    }
    for (int64_t i = start; i < end; ++i) {
      if (errors[i].empty()) continue;
      // ReadImage's messages already name the file; the others do not.
      if (errors[i].find(paths[i]) != std::string::npos) throw Error(errors[i]);
      throw Error(paths[i] + ": " + errors[i]);
    }
    if (progress) progress(static_cast<size_t>(end));
  }
  return descriptors;
}

}  // namespace vprfilter
