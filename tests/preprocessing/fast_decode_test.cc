// PreprocessOptions::fast_decode: the JPEG header parser, the choice of the reduction factor and
// LoadBatch with reduced decoding against the full decode.

#include "preprocessing/fast_decode.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "test_support.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {
namespace {

// A smooth test picture (gradients and circles): JPEG keeps it well at every scale.
cv::Mat Picture(int rows, int cols) {
  cv::Mat m(rows, cols, CV_8UC3);
  for (int y = 0; y < rows; ++y) {
    for (int x = 0; x < cols; ++x) {
      m.at<cv::Vec3b>(y, x) =
          cv::Vec3b(static_cast<uchar>(255 * x / cols), static_cast<uchar>(255 * y / rows),
                    static_cast<uchar>(128 + 100 * std::sin(x * 0.05)));
    }
  }
  cv::circle(m, {cols / 3, rows / 2}, rows / 4, {20, 200, 60}, -1);
  return m;
}

PreprocessOptions Input(int width, int height) {
  PreprocessOptions o;
  o.width = width;
  o.height = height;
  return o;
}

TEST(FastDecode, JpegHeaderGivesTheSize) {
  testing::TempDir tmp;
  const std::string jpg = (tmp / "a.jpg").string(), png = (tmp / "a.png").string();
  ASSERT_TRUE(cv::imwrite(jpg, Picture(270, 481)));
  ASSERT_TRUE(cv::imwrite(png, Picture(10, 12)));
  const auto size = internal::JpegImageSize(jpg);
  ASSERT_TRUE(size.has_value());
  EXPECT_EQ(size->width, 481);
  EXPECT_EQ(size->height, 270);
  EXPECT_FALSE(internal::JpegImageSize(png).has_value());
  EXPECT_FALSE(internal::JpegImageSize((tmp / "missing.jpg").string()).has_value());
  // Truncated inside the header: no size, no crash.
  std::ifstream in(jpg, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  std::ofstream((tmp / "cut.jpg").string(), std::ios::binary) << bytes.substr(0, 30);
  EXPECT_FALSE(internal::JpegImageSize((tmp / "cut.jpg").string()).has_value());
}

TEST(FastDecode, LargestFactorKeepingTheInputAndDividingTheCrop) {
  const cv::Size gardens_point(960, 540);
  EXPECT_EQ(internal::ReducedDecodeFactor(gardens_point, Input(227, 227)), 2);
  EXPECT_EQ(internal::ReducedDecodeFactor(gardens_point, Input(224, 128)), 4);  // 240 x 135
  EXPECT_EQ(internal::ReducedDecodeFactor(gardens_point, Input(120, 68)), 8);   // ceil(67.5)
  EXPECT_EQ(internal::ReducedDecodeFactor(gardens_point, Input(481, 100)), 1);
  PreprocessOptions cropped = Input(224, 128);
  cropped.crop = {2, 0, 0, 0};  // divisible by 2 only
  EXPECT_EQ(internal::ReducedDecodeFactor(gardens_point, cropped), 2);
  cropped.crop = {3, 0, 0, 0};
  EXPECT_EQ(internal::ReducedDecodeFactor(gardens_point, cropped), 1);
  cropped.crop = {0, 0, 8, 480};  // 480 x 540 left: 1/2 gives 240 x 270
  EXPECT_EQ(internal::ReducedDecodeFactor(gardens_point, cropped), 2);
}

TEST(FastDecode, LoadBatchIsCloseToTheFullDecodeAndOnlyForJpeg) {
  testing::TempDir tmp;
  const cv::Mat picture = Picture(540, 960);
  const std::string jpg = (tmp / "a.jpg").string(), png = (tmp / "a.png").string();
  ASSERT_TRUE(cv::imwrite(jpg, picture));
  ASSERT_TRUE(cv::imwrite(png, picture));
  PreprocessOptions full = Input(227, 227);
  full.crop = {20, 40, 0, 100};
  PreprocessOptions fast = full;
  fast.fast_decode = true;
  EXPECT_NE(full.Describe(), fast.Describe());  // descriptor caches keep them apart
  const Tensor a = LoadBatch({jpg, png}, full), b = LoadBatch({jpg, png}, fast);
  const int64_t per_image = a.size() / 2;
  double diff = 0;
  bool same = true;
  for (int64_t i = 0; i < per_image; ++i) {
    diff += std::abs(a.data()[i] - b.data()[i]);
    same = same && a.data()[i] == b.data()[i];
  }
  EXPECT_FALSE(same) << "the JPEG was not decoded at reduced size";
  EXPECT_LT(diff / static_cast<double>(per_image), 3.0) << "mean absolute difference in 0..255";
  for (int64_t i = per_image; i < a.size(); ++i) {
    ASSERT_EQ(a.data()[i], b.data()[i]) << "a PNG is always decoded in full";
  }
}

}  // namespace
}  // namespace vprfilter
