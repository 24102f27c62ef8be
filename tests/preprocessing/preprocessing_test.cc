#include "vprfilter/preprocessing/preprocessing.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include <opencv2/dnn.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::FloatNear;
using ::testing::HasSubstr;
using ::testing::Pointwise;

cv::Mat RandomImage(int rows, int cols, int type = CV_8UC3) {
  cv::Mat m(rows, cols, type);
  cv::RNG rng(12345);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  return m;
}

std::vector<float> Preprocess(const cv::Mat& image, const PreprocessOptions& o) {
  std::vector<float> out(3 * static_cast<size_t>(o.width) * o.height);
  PreprocessImage(image, o, out.data());
  return out;
}

float MaxAbsDiff(const std::vector<float>& ours, const cv::Mat& blob) {
  EXPECT_EQ(static_cast<size_t>(blob.total()), ours.size());
  const float* b = blob.ptr<float>();
  float worst = 0;
  for (size_t i = 0; i < ours.size(); ++i) worst = std::max(worst, std::abs(ours[i] - b[i]));
  return worst;
}

template <typename F>
std::string ErrorOf(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(PreprocessImage, MatchesBlobFromImageWithLinearResize) {
  const cv::Mat image = RandomImage(48, 64);
  struct Case {
    int w, h;
    ChannelOrder order;
  };
  // Downscale, upscale, and the same size (no resize).
  for (const Case& c : {Case{31, 23, ChannelOrder::kBGR}, Case{100, 77, ChannelOrder::kRGB},
                        Case{64, 48, ChannelOrder::kBGR}, Case{64, 48, ChannelOrder::kRGB}}) {
    PreprocessOptions o;
    o.width = c.w;
    o.height = c.h;
    o.resize = ResizeMethod::kLinear;
    o.channel_order = c.order;
    o.mean = {104, 117, 123};  // network channel order, as blobFromImage takes it
    o.scale = 0.017f;
    const bool swap = c.order == ChannelOrder::kRGB;
    const cv::Mat blob = cv::dnn::blobFromImage(image, o.scale, cv::Size(c.w, c.h),
                                                cv::Scalar(104, 117, 123), swap, false);
    EXPECT_LT(MaxAbsDiff(Preprocess(image, o), blob), 1e-4f) << c.w << "x" << c.h;
  }
}

TEST(PreprocessImage, MatchesBlobFromImageOnAnImageFromDisk) {
  VPRFILTER_REQUIRE_SHARED("images/owl.jpg");
  const cv::Mat image = ReadImage((testing::SharedDirIfPresent() / "images/owl.jpg").string());
  PreprocessOptions o;
  o.width = o.height = 227;
  o.resize = ResizeMethod::kLinear;
  o.mean = {104, 117, 123};
  const cv::Mat blob = cv::dnn::blobFromImage(image, 1.0, cv::Size(227, 227),
                                              cv::Scalar(104, 117, 123), false, false);
  EXPECT_LT(MaxAbsDiff(Preprocess(image, o), blob), 1e-4f);
}

TEST(PreprocessImage, CropIsAppliedBeforeResize) {
  const cv::Mat image = RandomImage(10, 12);
  PreprocessOptions o;
  o.crop = {1, 2, 3, 4};  // top, bottom, left, right
  o.width = 12 - 3 - 4;
  o.height = 10 - 1 - 2;  // already the cropped size: no resize, values are the pixels
  const auto out = Preprocess(image, o);
  const size_t plane = static_cast<size_t>(o.width) * o.height;
  for (int y = 0; y < o.height; ++y) {
    for (int x = 0; x < o.width; ++x) {
      const cv::Vec3b px = image.at<cv::Vec3b>(y + 1, x + 3);
      for (int c = 0; c < 3; ++c) EXPECT_EQ(out[c * plane + y * o.width + x], px[c]);
    }
  }
  // With a resize the result equals resizing the cropped region.
  o.width = 4;
  o.height = 3;
  o.resize = ResizeMethod::kArea;
  const cv::Mat roi = image(cv::Rect(3, 1, 5, 7)).clone();
  cv::Mat small;
  cv::resize(roi, small, cv::Size(4, 3), 0, 0, cv::INTER_AREA);
  EXPECT_EQ(Preprocess(image, o)[0], small.at<cv::Vec3b>(0, 0)[0]);
}

TEST(PreprocessImage, CropLeavingNothingIsAnError) {
  const cv::Mat image = RandomImage(10, 12);
  PreprocessOptions o;
  o.width = o.height = 4;
  o.crop = {5, 5, 0, 0};
  const std::string message = ErrorOf([&] { Preprocess(image, o); });
  EXPECT_THAT(message, HasSubstr("crop 5,5,0,0"));
  EXPECT_THAT(message, HasSubstr("12x10"));
  o.crop = {0, 0, 6, 6};
  EXPECT_THAT(ErrorOf([&] { Preprocess(image, o); }), HasSubstr("leaves nothing"));
}

TEST(PreprocessImage, MeanScaleStdAndRgbOrder) {
  cv::Mat image(2, 3, CV_8UC3, cv::Scalar(10, 20, 30));  // B, G, R
  PreprocessOptions o;
  o.width = 3;
  o.height = 2;
  o.channel_order = ChannelOrder::kRGB;
  o.mean = {1, 2, 3};  // R, G, B
  o.scale = 2.0f;
  o.std = {4, 8, 16};
  const auto out = Preprocess(image, o);
  EXPECT_FLOAT_EQ(out[0], (30 - 1) * 2.0f / 4);    // plane 0 = R
  EXPECT_FLOAT_EQ(out[6], (20 - 2) * 2.0f / 8);    // plane 1 = G
  EXPECT_FLOAT_EQ(out[12], (10 - 3) * 2.0f / 16);  // plane 2 = B
  EXPECT_FLOAT_EQ(out[17], out[12]);

  o.channel_order = ChannelOrder::kBGR;
  const auto bgr = Preprocess(image, o);
  EXPECT_FLOAT_EQ(bgr[0], (10 - 1) * 2.0f / 4);
  EXPECT_FLOAT_EQ(bgr[12], (30 - 3) * 2.0f / 16);
}

TEST(PreprocessImage, GreyAndFourChannelImagesAreConverted) {
  PreprocessOptions o;
  o.width = 2;
  o.height = 2;
  const cv::Mat grey(2, 2, CV_8UC1, cv::Scalar(77));
  EXPECT_THAT(Preprocess(grey, o), ::testing::Each(77.0f));
  const cv::Mat bgra(2, 2, CV_8UC4, cv::Scalar(1, 2, 3, 255));
  const auto out = Preprocess(bgra, o);
  EXPECT_EQ(out[0], 1);
  EXPECT_EQ(out[4], 2);
  EXPECT_EQ(out[8], 3);
}

TEST(PreprocessImage, LanczosIsTheDefaultAndMatchesOpenCv) {
  const cv::Mat image = RandomImage(40, 50);
  PreprocessOptions o;
  o.width = 17;
  o.height = 13;
  EXPECT_EQ(o.resize, ResizeMethod::kLanczos);
  cv::Mat expected;
  cv::resize(image, expected, cv::Size(17, 13), 0, 0, cv::INTER_LANCZOS4);
  const auto out = Preprocess(image, o);
  EXPECT_EQ(out[5 * 17 + 3], expected.at<cv::Vec3b>(5, 3)[0]);
  EXPECT_EQ(out[2 * 17 * 13 + 12 * 17 + 16], expected.at<cv::Vec3b>(12, 16)[2]);
}

TEST(PreprocessImage, BadOptionsAreErrors) {
  const cv::Mat image = RandomImage(4, 4);
  PreprocessOptions o;
  EXPECT_THAT(ErrorOf([&] { Preprocess(image, o); }), HasSubstr("input size"));
  o.width = o.height = 2;
  o.std = {1, 0, 1};
  EXPECT_THAT(ErrorOf([&] { Preprocess(image, o); }), HasSubstr("std"));
  o.std = {1, 1, 1};
  o.mean = {1, 2};
  EXPECT_THAT(ErrorOf([&] { Preprocess(image, o); }), HasSubstr("mean"));
}

TEST(ReadImage, UndecodableAndMissingFilesNameTheFile) {
  testing::TempDir dir;
  const std::string garbage = (dir / "x.jpg").string();
  std::ofstream(garbage, std::ios::binary) << "this is not a jpeg \x01\x02\x03";
  EXPECT_THAT(ErrorOf([&] { ReadImage(garbage); }), HasSubstr("cannot decode image " + garbage));
  const std::string missing = (dir / "missing.png").string();
  EXPECT_THAT(ErrorOf([&] { ReadImage(missing); }), HasSubstr(missing));
}

TEST(LoadBatch, StacksPreprocessedImages) {
  testing::TempDir dir;
  const cv::Mat a = RandomImage(20, 30);
  const cv::Mat b = RandomImage(25, 15);
  const std::string pa = (dir / "a.png").string(), pb = (dir / "b.png").string();
  ASSERT_TRUE(cv::imwrite(pa, a));
  ASSERT_TRUE(cv::imwrite(pb, b));
  PreprocessOptions o;
  o.width = 9;
  o.height = 7;
  o.mean = {1, 2, 3};
  const Tensor batch = LoadBatch({pa, pb, pa}, o);
  EXPECT_THAT(batch.shape(), ElementsAre(3, 3, 7, 9));
  const auto ea = Preprocess(a, o), eb = Preprocess(b, o);
  const size_t n = ea.size();
  EXPECT_TRUE(std::equal(ea.begin(), ea.end(), batch.data()));
  EXPECT_TRUE(std::equal(eb.begin(), eb.end(), batch.data() + n));
  EXPECT_TRUE(std::equal(ea.begin(), ea.end(), batch.data() + 2 * n));
  EXPECT_THAT(LoadBatch({}, o).shape(), ElementsAre(0, 3, 7, 9));
}

TEST(LoadBatch, ErrorsNameTheFile) {
  testing::TempDir dir;
  const std::string good = (dir / "good.png").string();
  ASSERT_TRUE(cv::imwrite(good, RandomImage(8, 8)));
  const std::string bad = (dir / "x.jpg").string();
  std::ofstream(bad, std::ios::binary) << "garbage";
  PreprocessOptions o;
  o.width = o.height = 4;
  EXPECT_THAT(ErrorOf([&] { LoadBatch({good, bad}, o); }), HasSubstr("cannot decode image " + bad));
  o.crop = {8, 0, 0, 0};
  EXPECT_THAT(ErrorOf([&] { LoadBatch({good}, o); }),
              ::testing::AllOf(HasSubstr(good), HasSubstr("leaves nothing")));
}

TEST(ParseCrop, AcceptsFourNonNegativeIntegers) {
  const Crop c = ParseCrop("20,140,0,5");
  EXPECT_EQ(c.top, 20);
  EXPECT_EQ(c.bottom, 140);
  EXPECT_EQ(c.left, 0);
  EXPECT_EQ(c.right, 5);
  const Crop spaced = ParseCrop(" 1, 2 ,3,4 ");
  EXPECT_EQ(spaced.top + spaced.bottom + spaced.left + spaced.right, 10);
}

TEST(ParseCrop, RejectsBadText) {
  for (const char* bad : {"", "1,2,3", "1,2,3,4,5", "1,2,3,4,", "a,b,c,d", "-1,0,0,0", "1.5,0,0,0",
                          "1,,2,3", "1 2 3 4", "99999999999,0,0,0"}) {
    const std::string message = ErrorOf([&] { ParseCrop(bad); });
    EXPECT_THAT(message, HasSubstr("PreprocessOptions::crop")) << "'" << bad << "'";
    EXPECT_THAT(message, HasSubstr("T,B,L,R")) << "'" << bad << "'";
  }
}

TEST(ParseImageSize, ReadsWidthThenHeight) {
  const ImageSize size = ParseImageSize("227x113", "--size");
  EXPECT_EQ(size.width, 227);
  EXPECT_EQ(size.height, 113);
  EXPECT_EQ(ParseImageSize("1x1", "size").width, 1);
}

TEST(ParseImageSize, RejectsBadTextNamingTheFieldAndTheForm) {
  for (const char* bad : {"", "227", "x227", "227x", "0x5", "5x0", "-4x4", "4x4x3", "4 x4", "4X4",
                          "1.5x2", "9999999999x1"}) {
    const std::string message = ErrorOf([&] { ParseImageSize(bad, "ModelSource::size"); });
    EXPECT_THAT(message, HasSubstr("ModelSource::size \"" + std::string(bad) + "\"")) << bad;
    EXPECT_THAT(message, HasSubstr("expected WxH")) << bad;
  }
}

TEST(ChannelOrder, AnyCaseReadsAndLowerCaseWrites) {
  for (const char* text : {"bgr", "BGR", "Bgr"}) {
    EXPECT_EQ(ChannelOrderFromString(text, "x"), ChannelOrder::kBGR) << text;
  }
  for (const char* text : {"rgb", "RGB"}) {
    EXPECT_EQ(ChannelOrderFromString(text, "x"), ChannelOrder::kRGB) << text;
  }
  for (const ChannelOrder order : {ChannelOrder::kBGR, ChannelOrder::kRGB}) {
    EXPECT_EQ(ChannelOrderFromString(ToString(order), "x"), order);
  }
  EXPECT_STREQ(ToString(ChannelOrder::kRGB), "rgb");
  EXPECT_EQ(ErrorOf([] { ChannelOrderFromString("gbr", "channel_order"); }),
            "channel_order 'gbr': expected bgr or rgb (any case)");
}

TEST(ParseResizeMethod, NamesAndErrors) {
  EXPECT_EQ(ParseResizeMethod("lanczos"), ResizeMethod::kLanczos);
  EXPECT_EQ(ParseResizeMethod("linear"), ResizeMethod::kLinear);
  EXPECT_EQ(ParseResizeMethod("area"), ResizeMethod::kArea);
  for (auto m : {ResizeMethod::kLanczos, ResizeMethod::kLinear, ResizeMethod::kArea}) {
    EXPECT_EQ(ParseResizeMethod(ResizeMethodName(m)), m);
  }
  const std::string message = ErrorOf([] { ParseResizeMethod("cubic"); });
  EXPECT_THAT(message, HasSubstr("PreprocessOptions::resize"));
  EXPECT_THAT(message, HasSubstr("'cubic'"));
  EXPECT_THAT(message, HasSubstr("lanczos, linear or area"));
}

TEST(PreprocessOptions, DescribeIsCompleteAndDistinguishesOptions) {
  PreprocessOptions o;
  o.width = 227;
  o.height = 227;
  o.mean = {104, 117, 123};
  EXPECT_EQ(o.Describe(),
            "227x227 crop=0,0,0,0 resize=lanczos order=BGR mean=104,117,123 scale=1 std=1,1,1");
  PreprocessOptions p = o;
  p.scale = 1.0f / 127.5f;
  EXPECT_NE(o.Describe(), p.Describe());
}

class ChannelMeansTest : public ::testing::Test {
 protected:
  std::string WriteNpyFile(const std::string& name, Shape shape, std::vector<float> values) {
    const std::string path = (dir_ / name).string();
    WriteNpy(path, Tensor(std::move(shape), std::move(values)));
    return path;
  }
  testing::TempDir dir_;
};

TEST_F(ChannelMeansTest, OneDimensional) {
  EXPECT_THAT(ReadChannelMeans(WriteNpyFile("m.npy", {3}, {1, 2, 3})), ElementsAre(1, 2, 3));
}

TEST_F(ChannelMeansTest, ChwAndHwc) {
  // 3 x 2 x 2: channel c holds c*10 + {0, 1, 2, 3} -> mean c*10 + 1.5.
  std::vector<float> chw;
  for (int c = 0; c < 3; ++c)
    for (int i = 0; i < 4; ++i) chw.push_back(c * 10.0f + i);
  EXPECT_THAT(ReadChannelMeans(WriteNpyFile("chw.npy", {3, 2, 2}, chw)),
              Pointwise(FloatNear(1e-5), std::vector<float>{1.5f, 11.5f, 21.5f}));
  std::vector<float> hwc;
  for (int i = 0; i < 4; ++i)
    for (int c = 0; c < 3; ++c) hwc.push_back(c * 10.0f + i);
  EXPECT_THAT(ReadChannelMeans(WriteNpyFile("hwc.npy", {2, 2, 3}, hwc)),
              Pointwise(FloatNear(1e-5), std::vector<float>{1.5f, 11.5f, 21.5f}));
}

TEST_F(ChannelMeansTest, BadShapeOrExtensionIsAnError) {
  const std::string bad = WriteNpyFile("bad.npy", {4, 4}, std::vector<float>(16));
  EXPECT_THAT(ErrorOf([&] { ReadChannelMeans(bad); }),
              ::testing::AllOf(HasSubstr(bad), HasSubstr("4x4")));
  EXPECT_THAT(ErrorOf([&] { ReadChannelMeans((dir_ / "mean.txt").string()); }),
              HasSubstr(".npy or .binaryproto"));
}

TEST_F(ChannelMeansTest, BinaryprotoMeanImage) {
  // Hand-written Caffe BlobProto: num=1 (field 1), channels=3 (2), height=1 (3), width=2 (4),
  // data (5, packed floats) = B: 10, 20; G: 30, 50; R: 0, 2.
  std::string bytes = {0x08, 0x01, 0x10, 0x03, 0x18, 0x01, 0x20, 0x02, 0x2a, 24};
  const float data[6] = {10, 20, 30, 50, 0, 2};
  bytes.append(reinterpret_cast<const char*>(data), sizeof(data));
  const std::string path = (dir_ / "mean.binaryproto").string();
  std::ofstream(path, std::ios::binary) << bytes;
  EXPECT_THAT(ReadChannelMeans(path), Pointwise(FloatNear(1e-5), std::vector<float>{15, 40, 1}));
}

TEST(ChannelMeansShared, HybridNetMean) {
  const std::string rel = "models/hybridnet_architecture/HybridNet_hybridnet_mean.npy";
  VPRFILTER_REQUIRE_SHARED(rel);
  const auto means = ReadChannelMeans((testing::SharedDirIfPresent() / rel).string());
  EXPECT_THAT(means, Pointwise(FloatNear(0.1), std::vector<float>{121.5f, 122.4f, 121.3f}));
}

}  // namespace
}  // namespace vprfilter
