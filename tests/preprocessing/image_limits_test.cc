// Limits before allocation (images): a JPEG or PNG whose header claims more than 2^28 pixels is
// refused, naming the file and its size, before the decoder allocates what the header claims. The
// files are written by hand: a header and no image data.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <string>

#include <opencv2/imgcodecs.hpp>

#include "preprocessing/fast_decode.h"
#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {
namespace {

using testing::ErrorMessageOf;
using ::testing::HasSubstr;

std::string BigEndian32(uint32_t v) {
  return {static_cast<char>(v >> 24), static_cast<char>(v >> 16), static_cast<char>(v >> 8),
          static_cast<char>(v)};
}

// The PNG signature and an IHDR chunk (8-bit RGB) claiming width x height; no IDAT.
std::string PngHeader(uint32_t width, uint32_t height) {
  std::string ihdr = BigEndian32(width) + BigEndian32(height) + std::string("\x08\x02\0\0\0", 5);
  return std::string("\x89PNG\r\n\x1a\n", 8) + BigEndian32(13) + "IHDR" + ihdr +
         BigEndian32(0);  // CRC (not checked before the size)
}

// SOI, an APP0 segment, then a baseline SOF0 frame header claiming width x height (3 components);
// no scan data.
std::string JpegHeader(uint16_t width, uint16_t height) {
  std::string s("\xFF\xD8", 2);
  s += std::string("\xFF\xE0\x00\x10JFIF\0\x01\x01\0\0\x01\0\x01\0\0", 18);
  s += std::string("\xFF\xC0\x00\x11\x08", 5);
  s += static_cast<char>(height >> 8);
  s += static_cast<char>(height & 0xff);
  s += static_cast<char>(width >> 8);
  s += static_cast<char>(width & 0xff);
  s += std::string("\x03\x01\x22\x00\x02\x11\x01\x03\x11\x01", 10);
  return s;
}

std::string Write(const testing::TempDir& dir, const std::string& name, const std::string& bytes) {
  const std::string path = (dir / name).string();
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

TEST(ImageLimits, HeaderSizesAreRead) {
  testing::TempDir dir;
  const auto png = internal::PngImageSize(Write(dir, "a.png", PngHeader(100000, 100000)));
  ASSERT_TRUE(png.has_value());
  EXPECT_EQ(png->width, 100000);
  EXPECT_EQ(png->height, 100000);
  const auto jpg = internal::JpegImageSize(Write(dir, "a.jpg", JpegHeader(65535, 40000)));
  ASSERT_TRUE(jpg.has_value());
  EXPECT_EQ(jpg->width, 65535);
  EXPECT_EQ(jpg->height, 40000);
  EXPECT_FALSE(internal::PngImageSize(Write(dir, "b.jpg", JpegHeader(10, 10))).has_value());
}

TEST(ImageLimits, HugePngIsRefusedBeforeDecoding) {
  testing::TempDir dir;
  const std::string path = Write(dir, "huge.png", PngHeader(100000, 100000));
  const std::string expected = "image " + path +
                               " is 100000x100000 pixels (from its PNG header), more than the "
                               "limit of 268435456 pixels (16384x16384)";
  EXPECT_EQ(ErrorMessageOf([&] { ReadImage(path); }), expected);
  PreprocessOptions options;
  options.width = options.height = 16;
  EXPECT_THAT(ErrorMessageOf([&] { LoadBatch({path}, options); }), HasSubstr(expected));
}

TEST(ImageLimits, HugeJpegIsRefusedBeforeDecodingAlsoWhenReduced) {
  testing::TempDir dir;
  // JPEG dimensions are 16-bit: 65535 x 65535 is the most a header can claim (4.3 gigapixels).
  const std::string path = Write(dir, "huge.jpg", JpegHeader(65535, 65535));
  const std::string expected = "image " + path +
                               " is 65535x65535 pixels (from its JPEG header), more than the "
                               "limit of 268435456 pixels (16384x16384)";
  EXPECT_EQ(ErrorMessageOf([&] { ReadImage(path); }), expected);
  PreprocessOptions options;
  options.width = options.height = 16;
  options.fast_decode = true;  // a reduced decode too allocates in proportion to the header
  EXPECT_THAT(ErrorMessageOf([&] { LoadBatch({path}, options); }), HasSubstr(expected));
}

TEST(ImageLimits, TheLimitItselfIsAllowed) {
  testing::TempDir dir;
  // 16384 x 16384 is exactly the limit: not refused for its size (then not decodable: no data).
  const std::string path = Write(dir, "edge.png", PngHeader(16384, 16384));
  EXPECT_NO_THROW(internal::CheckImageSize(path));
  EXPECT_THROW(internal::CheckImageSize(Write(dir, "over.png", PngHeader(16385, 16384))), Error);
  // A real image decodes as before.
  const std::string real = (dir / "real.png").string();
  ASSERT_TRUE(cv::imwrite(real, cv::Mat(20, 30, CV_8UC3, cv::Scalar(1, 2, 3))));
  EXPECT_EQ(ReadImage(real).cols, 30);
}

}  // namespace
}  // namespace vprfilter
