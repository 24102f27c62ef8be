#include "fast_decode.h"

#include <algorithm>
#include <array>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {

std::optional<cv::Size> JpegImageSize(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  auto byte = [&]() -> int { return in.get(); };  // EOF is -1
  if (byte() != 0xFF || byte() != 0xD8) return std::nullopt;
  while (in) {
    int marker = byte();
    if (marker != 0xFF) return std::nullopt;
    while (marker == 0xFF) marker = byte();  // fill bytes
    if (marker < 0) return std::nullopt;
    if (marker == 0xD8 || marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;
    if (marker == 0xD9 || marker == 0xDA) return std::nullopt;  // no frame header before data
    const int high = byte(), low = byte();
    if (low < 0) return std::nullopt;
    const int length = (high << 8) | low;
    if (length < 2) return std::nullopt;
    // SOF0..SOF15 except DHT (C4), JPG (C8) and DAC (CC): precision, height, width.
    const bool frame =
        marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (frame) {
      std::array<int, 5> v{};
      for (int& b : v) b = byte();
      if (v[4] < 0) return std::nullopt;
      const int height = (v[1] << 8) | v[2], width = (v[3] << 8) | v[4];
      if (width <= 0 || height <= 0) return std::nullopt;
      return cv::Size(width, height);
    }
    in.seekg(length - 2, std::ios::cur);
  }
  return std::nullopt;
}

std::optional<cv::Size> PngImageSize(const std::string& path) {
  // Signature (8 bytes), then the IHDR chunk: length (4), "IHDR", width (4), height (4), all
  // big-endian; IHDR must come first.
  static constexpr unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  std::ifstream in(path, std::ios::binary);
  std::array<unsigned char, 24> b{};
  if (!in.read(reinterpret_cast<char*>(b.data()), b.size())) return std::nullopt;
  if (!std::equal(b.begin(), b.begin() + 8, kSignature)) return std::nullopt;
  if (b[12] != 'I' || b[13] != 'H' || b[14] != 'D' || b[15] != 'R') return std::nullopt;
  auto be32 = [&](int at) {
    return (uint32_t{b[at]} << 24) | (uint32_t{b[at + 1]} << 16) | (uint32_t{b[at + 2]} << 8) |
           uint32_t{b[at + 3]};
  };
  const uint32_t width = be32(16), height = be32(20);
  // The PNG specification caps both at 2^31 - 1.
  if (width == 0 || height == 0 || width > 0x7fffffffu || height > 0x7fffffffu) {
    return std::nullopt;
  }
  return cv::Size(static_cast<int>(width), static_cast<int>(height));
}

void CheckImageSize(const std::string& path) {
  const char* format = "JPEG";
  std::optional<cv::Size> size = JpegImageSize(path);
  if (!size) {
    format = "PNG";
    size = PngImageSize(path);
  }
  if (!size) return;
  const int64_t pixels = int64_t{size->width} * size->height;
  if (pixels > kMaxImagePixels) {
    throw Error("image " + path + " is " + std::to_string(size->width) + "x" +
                std::to_string(size->height) + " pixels (from its " + format +
                " header), more than the limit of " + std::to_string(kMaxImagePixels) +
                " pixels (16384x16384)");
  }
}

int ReducedDecodeFactor(const cv::Size& size, const PreprocessOptions& options) {
  const Crop& c = options.crop;
  for (int factor : {8, 4, 2}) {
    if (c.top % factor || c.bottom % factor || c.left % factor || c.right % factor) continue;
    // libjpeg's scaled size is ceil(size / factor).
    const int cols = (size.width + factor - 1) / factor - (c.left + c.right) / factor;
    const int rows = (size.height + factor - 1) / factor - (c.top + c.bottom) / factor;
    if (cols >= options.width && rows >= options.height) return factor;
  }
  return 1;
}

cv::Mat ReadImageForInput(const std::string& path, const PreprocessOptions& options, Crop& crop) {
  crop = options.crop;
  if (options.fast_decode) {
    if (const std::optional<cv::Size> size = JpegImageSize(path)) {
      CheckImageSize(path);  // a reduced decode still allocates in proportion to the header
      const int factor = ReducedDecodeFactor(*size, options);
      if (factor > 1) {
        const int flag = factor == 8   ? cv::IMREAD_REDUCED_COLOR_8
                         : factor == 4 ? cv::IMREAD_REDUCED_COLOR_4
                                       : cv::IMREAD_REDUCED_COLOR_2;
        cv::Mat image = cv::imread(path, flag);
        const Crop scaled{crop.top / factor, crop.bottom / factor, crop.left / factor,
                          crop.right / factor};
        // An EXIF rotation swaps the axes the header gave: then decode in full.
        if (!image.empty() && image.cols - scaled.left - scaled.right >= options.width &&
            image.rows - scaled.top - scaled.bottom >= options.height) {
          crop = scaled;
          return image;
        }
      }
    }
  }
  return ReadImage(path);
}

}  // namespace vprfilter::internal
