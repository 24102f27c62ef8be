// SeqSLAM's raw-pixel descriptor against values computed by hand (grey level, patch statistics)
// and, for MATLAB's imresize, against a literal numpy transliteration of imresize.m (R2013).

#include "vprfilter/descriptors/pixel_descriptor.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "test_support.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;

cv::Mat Gray(int rows, int cols, std::vector<uint8_t> values) {
  cv::Mat m(rows, cols, CV_8UC1);
  std::copy(values.begin(), values.end(), m.data);
  return m;
}

std::vector<uint8_t> Values(const cv::Mat& m) { return {m.datastart, m.dataend}; }

// The hand example: 2 pixels 100, 12 pixels 101, 50 pixels 102 (column by column). mean 101.75,
// squared deviations 2 * 1.75^2 + 12 * 0.75^2 + 50 * 0.25^2 = 16, std (n - 1) = sqrt(16 / 63) =
// 0.503953, so z = -3.4725, -1.4882, 0.4961 -> 124, 126, 127. (The population std, 0.5, would give
// the ties -3.5, -1.5, 0.5 and, rounded away from zero, 123, 125, 128.)
void FillHandPatch(cv::Mat& image, int r0, int c0) {
  int k = 0;
  for (int c = 0; c < 8; ++c) {
    for (int r = 0; r < 8; ++r, ++k) {
      image.at<uint8_t>(r0 + r, c0 + c) = k < 2 ? 100 : k < 14 ? 101 : 102;
    }
  }
}

void ExpectHandPatch(const cv::Mat& image, int r0, int c0) {
  int k = 0;
  for (int c = 0; c < 8; ++c) {
    for (int r = 0; r < 8; ++r, ++k) {
      const int expected = k < 2 ? 124 : k < 14 ? 126 : 127;
      EXPECT_EQ(image.at<uint8_t>(r0 + r, c0 + c), expected) << "row " << r << " col " << c;
    }
  }
}

TEST(MatlabGray, RoundsMatlabsWeightedSum) {
  cv::Mat bgr(1, 4, CV_8UC3);
  bgr.at<cv::Vec3b>(0, 0) = {10, 20, 30};     // 0.2989*30 + 0.5870*20 + 0.1140*10 = 21.849 -> 22
  bgr.at<cv::Vec3b>(0, 1) = {20, 60, 0};      // 37.503 -> 38 (OpenCV's fixed-point weights: 37)
  bgr.at<cv::Vec3b>(0, 2) = {255, 255, 255};  // the weights sum to 1 - 1e-15: 255
  bgr.at<cv::Vec3b>(0, 3) = {0, 0, 255};      // red: 76.229 -> 76
  EXPECT_EQ(Values(MatlabGray(bgr)), (std::vector<uint8_t>{22, 38, 255, 76}));
  const cv::Mat grey = Gray(1, 2, {3, 250});
  EXPECT_EQ(Values(MatlabGray(grey)), (std::vector<uint8_t>{3, 250}));
  cv::Mat bgra(1, 1, CV_8UC4, cv::Scalar(20, 60, 0, 9));
  EXPECT_EQ(Values(MatlabGray(bgra)), (std::vector<uint8_t>{38}));
  EXPECT_THAT(testing::ErrorMessageOf([] { MatlabGray(cv::Mat(2, 2, CV_16UC1)); }),
              HasSubstr("8-bit"));
}

TEST(PatchNormalize, HandStatisticsRemainderAndConstantPatch) {
  // 9 rows x 11 columns: one whole 8 x 8 patch; row 8 and columns 8..10 are outside every whole
  // patch and keep their grey values.
  cv::Mat image(9, 11, CV_8UC1, cv::Scalar(200));
  FillHandPatch(image, 0, 0);
  PatchNormalize(image, 8);
  ExpectHandPatch(image, 0, 0);
  for (int c = 0; c < 11; ++c) EXPECT_EQ(image.at<uint8_t>(8, c), 200) << c;
  for (int r = 0; r < 9; ++r) EXPECT_EQ(image.at<uint8_t>(r, 10), 200) << r;

  // A constant patch: (p - mean) / std = 0 / 0 = NaN, and uint8(NaN) = 0.
  cv::Mat two(8, 16, CV_8UC1, cv::Scalar(77));
  FillHandPatch(two, 0, 0);
  PatchNormalize(two, 8);
  ExpectHandPatch(two, 0, 0);
  EXPECT_EQ(cv::countNonZero(two.colRange(8, 16)), 0);

  // 2 x 2 patches of {0, 0, 0, 4}: mean 1, std sqrt(12 / 3) = 2, z = -0.5 (rounds to -1) and 1.5
  // (rounds to 2): 126 and 129.
  cv::Mat small = Gray(2, 4, {0, 0, 9, 9, 0, 4, 9, 9});
  PatchNormalize(small, 2);
  EXPECT_EQ(Values(small), (std::vector<uint8_t>{126, 126, 0, 0, 126, 129, 0, 0}));
}

TEST(MatlabResizeLanczos3, EqualsTheTransliterationOfImresize) {
  // Expected values from a literal numpy transliteration of imresize.m's contributions() and
  // imresizemex (uint8 after each pass).
  const cv::Mat a = Gray(4, 6, {10, 200, 30,  90,  250, 0,   60,  120, 180, 240, 15, 75,
                                5,  55,  105, 155, 205, 255, 255, 0,   128, 64,  32, 16});
  EXPECT_EQ(Values(MatlabResizeLanczos3(a, 3, 2)),
            (std::vector<uint8_t>{76, 156, 115, 88, 109, 116}));
  // Columns shrink more than rows: columns first.
  const cv::Mat b = Gray(3, 8, {0,  255, 0,  255, 0,   255, 0, 255, 10,  20,  30, 40,
                                50, 60,  70, 80,  200, 100, 0, 50,  150, 250, 25, 5});
  EXPECT_EQ(Values(MatlabResizeLanczos3(b, 3, 3)),
            (std::vector<uint8_t>{106, 128, 149, 18, 45, 72, 98, 108, 87}));
  // Upsampling (no antialiasing), with values clipped to 0..255.
  const cv::Mat c = Gray(2, 3, {0, 255, 7, 90, 3, 200});
  EXPECT_EQ(Values(MatlabResizeLanczos3(c, 5, 4)),
            (std::vector<uint8_t>{0,  128, 255, 126, 0,   22,  103, 202, 123, 46,
                                  81, 55,  56,  119, 174, 114, 30,  0,   116, 243}));
  // The same size gives the image back; a constant image stays constant.
  EXPECT_EQ(Values(MatlabResizeLanczos3(a, 6, 4)), Values(a));
  const cv::Mat flat(40, 60, CV_8UC1, cv::Scalar(93));
  const cv::Mat resized = MatlabResizeLanczos3(flat, 7, 5);
  EXPECT_EQ(resized.size(), cv::Size(7, 5));
  EXPECT_EQ(cv::countNonZero(resized != 93), 0);
}

TEST(PixelDescriptor, WholePathRowMajorAndOptions) {
  PixelDescriptorOptions o;
  EXPECT_EQ(o.width, 64);
  EXPECT_EQ(o.height, 32);
  EXPECT_EQ(o.patch_size, 8);
  EXPECT_EQ(PixelDescriptorLength(o), 2048);
  EXPECT_EQ(o.Describe(), "seqslam-pixels 64x32 patch 8");
  // An 8 x 16 grey-valued BGR image at its own size: no resize, the hand patch on the left, a
  // constant patch on the right, written row by row.
  cv::Mat grey(8, 16, CV_8UC1, cv::Scalar(5));
  FillHandPatch(grey, 0, 0);
  cv::Mat bgr;
  cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
  o.width = 16;
  o.height = 8;
  std::vector<float> d(PixelDescriptorLength(o));
  ComputePixelDescriptor(bgr, o, d.data());
  cv::Mat expected = grey.clone();
  PatchNormalize(expected, 8);
  for (int r = 0; r < 8; ++r) {
    for (int c = 0; c < 16; ++c) EXPECT_EQ(d[r * 16 + c], expected.at<uint8_t>(r, c));
  }
  EXPECT_EQ(d[0], 124);                       // (0, 0) is the first of the two 100s
  EXPECT_EQ(d[15], 0);                        // constant patch
  ComputePixelDescriptor(grey, o, d.data());  // a grey image: the same, and left untouched
  EXPECT_EQ(d[0], 124);
  EXPECT_EQ(grey.at<uint8_t>(0, 0), 100);

  o.patch_size = 1;
  EXPECT_THAT(testing::ErrorMessageOf([&] { o.Check(); }),
              HasSubstr("PixelDescriptorOptions::patch_size must be >= 2, got 1"));
  o.patch_size = 8;
  o.width = 0;
  EXPECT_THAT(testing::ErrorMessageOf([&] { o.Check(); }),
              HasSubstr("PixelDescriptorOptions::width"));
}

TEST(PixelDescriptor, FilesInOrderAndErrorsNameTheFile) {
  testing::TempDir tmp;
  std::vector<std::string> paths;
  for (int i = 0; i < 3; ++i) {
    cv::Mat image(32, 64, CV_8UC3);
    cv::theRNG().state = 7 + i;
    cv::randu(image, cv::Scalar::all(0), cv::Scalar::all(255));
    paths.push_back((tmp / ("im" + std::to_string(i) + ".png")).string());
    cv::imwrite(paths.back(), image);
  }
  size_t last = 0;
  const Tensor d = DescribePixelFiles(paths, {}, [&](size_t done) { last = done; });
  EXPECT_EQ(d.shape(), (Shape{3, 2048}));
  EXPECT_EQ(last, 3u);
  std::vector<float> one(2048);
  ComputePixelDescriptor(cv::imread(paths[1]), {}, one.data());
  EXPECT_TRUE(std::equal(one.begin(), one.end(), d.data() + 2048));
  paths.push_back((tmp / "missing.png").string());
  EXPECT_THAT(testing::ErrorMessageOf([&] { DescribePixelFiles(paths, {}); }),
              HasSubstr("missing.png"));
}

TEST(DescriptorKind, Strings) {
  EXPECT_STREQ(ToString(DescriptorKind::kCnn), "cnn");
  EXPECT_STREQ(ToString(DescriptorKind::kSeqSlamPixels), "seqslam-pixels");
  EXPECT_EQ(DescriptorKindFromString("seqslam-pixels"), DescriptorKind::kSeqSlamPixels);
  EXPECT_EQ(DescriptorKindFromString("cnn"), DescriptorKind::kCnn);
  EXPECT_THAT(testing::ErrorMessageOf([] { DescriptorKindFromString("sift"); }),
              HasSubstr("'sift': expected cnn or seqslam-pixels"));
}

}  // namespace
}  // namespace vprfilter
