#include "vprfilter/preprocessing/preprocessing.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/text_fields.h"
#include "fast_decode.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/importers/caffe_importer.h"

namespace vprfilter {
namespace {

std::string CropText(const Crop& c) {
  return std::to_string(c.top) + "," + std::to_string(c.bottom) + "," + std::to_string(c.left) +
         "," + std::to_string(c.right);
}

// Text that reads back as the same float (9 significant digits), so Describe() can be a cache key.
std::string FloatText(float v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.9g", static_cast<double>(v));
  return buf;
}

std::string FloatList(const std::vector<float>& values) {
  std::string s;
  for (size_t i = 0; i < values.size(); ++i) {
    if (i) s += ',';
    s += FloatText(values[i]);
  }
  return s;
}

int CvInterpolation(ResizeMethod method) {
  switch (method) {
    case ResizeMethod::kLanczos:
      return cv::INTER_LANCZOS4;
    case ResizeMethod::kLinear:
      return cv::INTER_LINEAR;
    case ResizeMethod::kArea:
      return cv::INTER_AREA;
  }
  return cv::INTER_LINEAR;
}

void ValidateOptions(const PreprocessOptions& o) {
  if (o.width <= 0 || o.height <= 0) {
    throw Error("preprocessing: network input size " + std::to_string(o.width) + "x" +
                std::to_string(o.height) + " is not positive");
  }
  if (o.mean.size() != 3 || o.std.size() != 3) {
    throw Error("preprocessing: mean and std need 3 values (one per channel), got " +
                std::to_string(o.mean.size()) + " and " + std::to_string(o.std.size()));
  }
  for (float s : o.std) {
    if (!(s != 0.0f)) throw Error("preprocessing: std " + FloatList(o.std) + " contains 0");
  }
  const Crop& c = o.crop;
  if (c.top < 0 || c.bottom < 0 || c.left < 0 || c.right < 0) {
    throw Error("PreprocessOptions::crop values must be >= 0, got " + CropText(c));
  }
}

}  // namespace

ResizeMethod ParseResizeMethod(const std::string& name) {
  if (name == "lanczos") return ResizeMethod::kLanczos;
  if (name == "linear") return ResizeMethod::kLinear;
  if (name == "area") return ResizeMethod::kArea;
  throw Error("PreprocessOptions::resize: unknown method '" + name +
              "' (expected lanczos, linear or area)");
}

const char* ResizeMethodName(ResizeMethod method) {
  switch (method) {
    case ResizeMethod::kLanczos:
      return "lanczos";
    case ResizeMethod::kLinear:
      return "linear";
    case ResizeMethod::kArea:
      return "area";
  }
  return "?";
}

const char* ToString(ChannelOrder order) { return order == ChannelOrder::kRGB ? "rgb" : "bgr"; }

ChannelOrder ChannelOrderFromString(const std::string& text, const std::string& what) {
  std::string lower = text;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (lower == "bgr") return ChannelOrder::kBGR;
  if (lower == "rgb") return ChannelOrder::kRGB;
  throw Error(what + " '" + text + "': expected bgr or rgb (any case)");
}

Crop ParseCrop(const std::string& text) {
  const auto fail = [&]() -> Error {
    return Error(
        "PreprocessOptions::crop: expected T,B,L,R (four non-negative pixel counts removed from "
        "the top, "
        "bottom, left and right, e.g. 20,140,0,0), got '" +
        text + "'");
  };
  int values[4];
  std::stringstream in(text);
  for (int i = 0; i < 4; ++i) {
    std::string field;
    if (!std::getline(in, field, ',')) throw fail();
    // Allow spaces around a number ("20, 140, 0, 0"), nothing else.
    const auto first = field.find_first_not_of(" \t");
    const auto last = field.find_last_not_of(" \t");
    if (first == std::string::npos) throw fail();
    field = field.substr(first, last - first + 1);
    if (field.size() > 9 ||
        !std::all_of(field.begin(), field.end(), [](unsigned char c) { return std::isdigit(c); })) {
      throw fail();
    }
    values[i] = std::stoi(field);
  }
  std::string rest;
  if (std::getline(in, rest) || text.empty() || text.back() == ',') throw fail();
  return Crop{values[0], values[1], values[2], values[3]};
}

ImageSize ParseImageSize(const std::string& text, const std::string& what) {
  const size_t x = text.find('x');
  const auto side = [&](const std::string& digits) {
    // At most 9 digits, so the value fits an int.
    const auto value = digits.size() <= 9 ? internal::ParseInt(digits) : std::nullopt;
    if (!value || *value < 1) {
      throw Error(what + " \"" + text +
                  "\": expected WxH, the width and the height as positive integers joined by x");
    }
    return static_cast<int>(*value);
  };
  if (x == std::string::npos) side("");
  return ImageSize{side(text.substr(0, x)), side(text.substr(x + 1))};
}

std::string PreprocessOptions::Describe() const {
  return std::to_string(width) + "x" + std::to_string(height) + " crop=" + CropText(crop) +
         " resize=" + ResizeMethodName(resize) +
         " order=" + (channel_order == ChannelOrder::kBGR ? "BGR" : "RGB") +
         " mean=" + FloatList(mean) + " scale=" + FloatText(scale) +
         " std=" + FloatList(this->std) + (fast_decode ? " fast_decode" : "");
}

cv::Mat ReadImage(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw Error("cannot read image " + path + " (no such file)");
  }
  internal::CheckImageSize(path);  // before the decoder allocates what the header claims
  cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
  if (image.empty()) throw Error("cannot decode image " + path);
  return image;
}

void PreprocessImage(const cv::Mat& bgr, const PreprocessOptions& options, float* out) {
  ValidateOptions(options);
  if (bgr.empty()) throw Error("preprocessing: empty image");
  if (bgr.depth() != CV_8U) throw Error("preprocessing: expected an 8-bit image");
  cv::Mat image;
  switch (bgr.channels()) {
    case 3:
      image = bgr;
      break;
    case 1:
      cv::cvtColor(bgr, image, cv::COLOR_GRAY2BGR);
      break;
    case 4:
      cv::cvtColor(bgr, image, cv::COLOR_BGRA2BGR);
      break;
    default:
      throw Error("preprocessing: expected a 1, 3 or 4 channel image, got " +
                  std::to_string(bgr.channels()) + " channels");
  }

  const Crop& c = options.crop;
  const int rows = image.rows - c.top - c.bottom;
  const int cols = image.cols - c.left - c.right;
  if (rows <= 0 || cols <= 0) {
    throw Error("crop " + CropText(c) + " (top,bottom,left,right) leaves nothing of a " +
                std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                " (width x height) image");
  }
  cv::Mat cropped = image(cv::Rect(c.left, c.top, cols, rows));  // a view, no copy

  // Resizing 8-bit data (then converting) is what blobFromImage does; resizing floats would
  // differ by rounding and by Lanczos overshoot no longer being clipped to 0..255.
  cv::Mat resized;
  if (cropped.cols == options.width && cropped.rows == options.height) {
    resized = cropped;
  } else {
    cv::resize(cropped, resized, cv::Size(options.width, options.height), 0, 0,
               CvInterpolation(options.resize));
  }

  // Output plane k holds network channel k; OpenCV pixels are B, G, R.
  const bool rgb = options.channel_order == ChannelOrder::kRGB;
  int source[3];
  float mean[3], factor[3];
  for (int k = 0; k < 3; ++k) {
    source[k] = rgb ? 2 - k : k;
    mean[k] = options.mean[k];
    // scale / std folded into one factor; with std = 1 it equals scale exactly, so the result is
    // bit-compatible with blobFromImage's (pixel - mean) * scalefactor in float.
    factor[k] = options.scale / options.std[k];
  }
  const int h = options.height, w = options.width;
  const size_t plane = static_cast<size_t>(h) * w;
  for (int y = 0; y < h; ++y) {
    const unsigned char* row = resized.ptr<unsigned char>(y);
    for (int k = 0; k < 3; ++k) {
      float* dst = out + k * plane + static_cast<size_t>(y) * w;
      const unsigned char* src = row + source[k];
      for (int x = 0; x < w; ++x) {
        dst[x] = (static_cast<float>(src[3 * x]) - mean[k]) * factor[k];
      }
    }
  }
}

Tensor LoadBatch(const std::vector<std::string>& paths, const PreprocessOptions& options) {
  ValidateOptions(options);
  const int64_t n = static_cast<int64_t>(paths.size());
  Tensor batch({n, 3, options.height, options.width});
  const size_t per_image = static_cast<size_t>(3) * options.height * options.width;

  // Exceptions must not leave an OpenMP region: keep each image's error and rethrow the first.
  std::vector<std::string> errors(paths.size());
  std::vector<char> failed(paths.size(), 0);
#pragma omp parallel for schedule(dynamic, 1)
  for (int64_t i = 0; i < n; ++i) {
    try {
      Crop crop;
      const cv::Mat image = internal::ReadImageForInput(paths[i], options, crop);
      if (crop == options.crop) {
        PreprocessImage(image, options, batch.data() + i * per_image);
      } else {  // decoded at reduced size: the crop in its pixels
        PreprocessOptions reduced = options;
        reduced.crop = crop;
        PreprocessImage(image, reduced, batch.data() + i * per_image);
      }
    } catch (const std::exception& e) {
      failed[i] = 1;
      errors[i] = e.what();
    }
  }
  for (int64_t i = 0; i < n; ++i) {
    if (!failed[i]) continue;
    const std::string& message = errors[i];
    // ReadImage's messages already name the file; PreprocessImage's do not.
    if (message.find(paths[i]) != std::string::npos) throw Error(message);
    throw Error(paths[i] + ": " + message);
  }
  return batch;
}

std::vector<float> ReadChannelMeans(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  if (ext == ".binaryproto") return ReadBinaryprotoChannelMeans(path);
  if (ext != ".npy") {
    throw Error("mean image " + path + ": expected a .npy or .binaryproto file");
  }
  const Tensor t = ReadNpy(path);
  const Shape& s = t.shape();
  if (s.size() == 1 && s[0] == 3) return t.values();
  const bool chw = s.size() == 3 && s[0] == 3;
  const bool hwc = s.size() == 3 && s[2] == 3;
  if (!chw && !hwc) {
    throw Error("mean image " + path + " has shape " + ShapeToString(s) +
                " (expected 3, 3 x H x W or H x W x 3)");
  }
  const int64_t pixels = chw ? s[1] * s[2] : s[0] * s[1];
  if (pixels == 0) throw Error("mean image " + path + " is empty (shape " + ShapeToString(s) + ")");
  double sums[3] = {0, 0, 0};  // double: 65k values of ~120 would lose digits in float
  const float* d = t.data();
  for (int64_t p = 0; p < pixels; ++p) {
    for (int c = 0; c < 3; ++c) sums[c] += chw ? d[c * pixels + p] : d[p * 3 + c];
  }
  std::vector<float> means(3);
  for (int c = 0; c < 3; ++c) means[c] = static_cast<float>(sums[c] / static_cast<double>(pixels));
  return means;
}

}  // namespace vprfilter
