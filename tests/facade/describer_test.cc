// Describer: parity with `vprfilter describe`, with decoded images and raw buffers, the filter
// checks, and options errors naming their fields.

#include "vprfilter/facade/describer.h"

#include <gtest/gtest.h>

#include <atomic>
#include <fstream>
#include <thread>

#include <opencv2/imgproc.hpp>

#include "facade_fixture.h"
#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/filtering/feature_map_filter.h"

namespace vprfilter {
namespace {

using testing::FacadeFixture;

void ExpectBitwiseEqual(const Tensor& a, const Tensor& b) {
  ASSERT_EQ(a.shape(), b.shape());
  for (int64_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a.data()[i], b.data()[i]) << "element " << i;
  }
}

TEST(DescriberTest, FilesEqualTheDescribeCommand) {
  FacadeFixture fx;
  const Describer describer(fx.Options());
  EXPECT_EQ(describer.dim(), 6 * 5);  // relu2: 6 maps, five regions each
  EXPECT_EQ(describer.layer(), "relu2");
  const Tensor library = describer.DescribeFiles(fx.images);
  const std::string out = (fx.dir / "cli.npy").string();
  const auto r =
      testing::RunCommand(std::string(VPRFILTER_CLI) + " describe --model " + fx.model.prototxt +
                          " --weights " + fx.model.weights + " --layer relu2 --images " +
                          (fx.dir / "images").string() + " --no-cache --quiet --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  ExpectBitwiseEqual(library, ReadNpy(out));
}

TEST(DescriberTest, DecodedImagesAndBuffersEqualFiles) {
  FacadeFixture fx;
  const Describer describer(fx.Options());
  const Tensor files = describer.DescribeFiles(fx.images);
  ExpectBitwiseEqual(describer.DescribeImages(fx.decoded, PixelFormat::kBGR), files);
  std::vector<cv::Mat> rgb;
  for (const cv::Mat& m : fx.decoded) {
    cv::Mat c;
    cv::cvtColor(m, c, cv::COLOR_BGR2RGB);
    rgb.push_back(c);
  }
  ExpectBitwiseEqual(describer.DescribeImages(rgb, PixelFormat::kRGB), files);

  // A buffer needs one size: describe the images cut to a common size both ways.
  const int h = 40, w = 50;
  std::vector<uint8_t> buffer;
  std::vector<cv::Mat> cut;
  for (const cv::Mat& m : fx.decoded) {
    cv::Mat c = m(cv::Rect(0, 0, w, h)).clone();
    buffer.insert(buffer.end(), c.data, c.data + c.total() * 3);
    cut.push_back(c);
  }
  const int64_t n = static_cast<int64_t>(cut.size());
  Tensor from_buffer({n, describer.dim()});
  describer.DescribePixels(buffer.data(), n, h, w, PixelFormat::kBGR, from_buffer.data());
  ExpectBitwiseEqual(from_buffer, describer.DescribeImages(cut));
}

TEST(DescriberTest, FilterChangesDescriptorsAndIdentity) {
  FacadeFixture fx;
  const Describer plain(fx.Options());
  FeatureMapFilter filter;
  filter.filter_layer = "relu1";
  filter.removed_channels = {5, 1};
  DescriberOptions o = fx.Options();
  o.filter = filter;
  const Describer filtered(o);
  EXPECT_EQ(filtered.identity().filter_layer, "relu1");
  EXPECT_EQ(filtered.identity().removed_channels, (std::vector<int64_t>{1, 5}));
  EXPECT_NE(plain.identity().Difference(filtered.identity()), "");
  EXPECT_EQ(plain.identity().Difference(Describer(fx.Options()).identity()), "");
  const Tensor a = plain.DescribeFiles(fx.images), b = filtered.DescribeFiles(fx.images);
  bool differs = false;
  for (int64_t i = 0; i < a.size(); ++i) differs |= a.data()[i] != b.data()[i];
  EXPECT_TRUE(differs);
  // The same filter from a file gives the same descriptors.
  const std::string path = (fx.dir / "f.json").string();
  WriteFeatureMapFilter(path, filter);
  DescriberOptions from_file = fx.Options();
  from_file.filter_path = path;
  ExpectBitwiseEqual(Describer(from_file).DescribeFiles(fx.images), b);
}

TEST(DescriberTest, FilterChecksNameTheProblem) {
  FacadeFixture fx;
  DescriberOptions o = fx.Options("relu1");
  o.filter = FeatureMapFilter{"relu2", {0}, nlohmann::json::object()};
  EXPECT_NE(
      testing::ErrorMessageOf([&] { Describer d(o); }).find("comes after the extraction layer"),
      std::string::npos);
  o = fx.Options();
  o.filter = FeatureMapFilter{"relu1", {8}, nlohmann::json::object()};  // relu1 has 8 maps
  EXPECT_NE(testing::ErrorMessageOf([&] { Describer d(o); }).find("8"), std::string::npos);
  o = fx.Options("no_such_layer");
  EXPECT_NE(testing::ErrorMessageOf([&] { Describer d(o); }).find("no_such_layer"),
            std::string::npos);

  // A filter that records other weights: an error, or with force a warning.
  const Describer plain(fx.Options());
  FeatureMapFilter other{"relu1", {0}, nlohmann::json::object()};
  nlohmann::json identity = ModelIdentityToJson(plain.model_identity());
  for (auto& file : identity["files"]) file["sha256"] = std::string(64, 'a');
  other.extra["model"] = identity;
  o = fx.Options();
  o.filter = other;
  EXPECT_NE(testing::ErrorMessageOf([&] { Describer d(o); }), "");
  o.force = true;
  std::vector<std::string> warnings;
  o.warning = [&](const std::string& m) { warnings.push_back(m); };
  EXPECT_NO_THROW(Describer d(o));
}

TEST(DescriberTest, OptionErrorsNameTheField) {
  FacadeFixture fx(1);
  DescriberOptions o = fx.Options();
  o.batch_size = 0;
  EXPECT_NE(
      testing::ErrorMessageOf([&] { o.Check(); }).find("DescriberOptions::batch_size must be >= 1"),
      std::string::npos);
  o = fx.Options();
  o.layer.clear();
  EXPECT_NE(testing::ErrorMessageOf([&] { o.Check(); }).find("DescriberOptions::layer"),
            std::string::npos);
  o = fx.Options();
  o.filter_path = "x.json";
  o.filter = FeatureMapFilter{};
  EXPECT_NE(testing::ErrorMessageOf([&] { o.Check(); }).find("not both"), std::string::npos);
  o = fx.Options();
  o.num_threads = -1;
  EXPECT_NE(testing::ErrorMessageOf([&] { Describer d(o); }).find("DescriberOptions::num_threads"),
            std::string::npos);
  const Describer d(fx.Options());
  EXPECT_NE(testing::ErrorMessageOf(
                [&] { d.DescribePixels(nullptr, 0, 4, 4, PixelFormat::kBGR, nullptr); }),
            "");
  EXPECT_NE(testing::ErrorMessageOf([&] { d.DescribeImages({cv::Mat()}); }).find("empty"),
            std::string::npos);
  cv::Mat wrong(8, 8, CV_32FC3);
  EXPECT_NE(testing::ErrorMessageOf([&] { d.DescribeImages({wrong}); }).find("8-bit"),
            std::string::npos);
  EXPECT_EQ(PixelFormatFromString(PixelFormatName(PixelFormat::kRGB)), PixelFormat::kRGB);
  EXPECT_NE(testing::ErrorMessageOf([] { PixelFormatFromString("yuv"); }).find("yuv"),
            std::string::npos);
}

TEST(DescriberTest, ReopensFromItsJson) {
  FacadeFixture fx;
  DescriberOptions o = fx.Options();
  o.filter = FeatureMapFilter{"relu1", {2}, nlohmann::json::object()};
  const Describer first(o);
  const DescriberOptions again = Describer::OptionsFromJson(first.ToJson(), "test");
  const Describer second(again);
  EXPECT_EQ(first.identity().Difference(second.identity()), "");
  ExpectBitwiseEqual(first.DescribeFiles(fx.images), second.DescribeFiles(fx.images));
  EXPECT_FALSE(first.ToJson()["preprocessing"].contains("fast_decode"));
  // Fast decoding is part of how the descriptors were made: kept and told apart.
  o.model.fast_decode = true;
  const Describer fast(o);
  ASSERT_EQ(fast.ToJson()["preprocessing"]["fast_decode"], true);
  const Describer reopened(Describer::OptionsFromJson(fast.ToJson(), "test"));
  EXPECT_EQ(fast.identity().Difference(reopened.identity()), "");
  EXPECT_NE(fast.identity().Difference(first.identity()), "");
  EXPECT_NE(testing::ErrorMessageOf([] {
              Describer::OptionsFromJson(nlohmann::json::object(), "db.vpr");
            }).find("db.vpr"),
            std::string::npos);
}

TEST(DescriberTest, Bf16IsAnotherIdentityRecordedAndCachedApart) {
  if (!CpuSupportsBFloat16()) GTEST_SKIP() << "this CPU has no native bf16 products";
  FacadeFixture fx;
  DescriberOptions o = fx.Options();
  o.cache.enabled = true;
  o.cache.dir = (fx.dir / "cache").string();
  const Describer f32(o);
  o.precision = ComputePrecision::kBFloat16;
  const Describer bf16(o);
  EXPECT_EQ(f32.identity().Difference(bf16.identity()), "precision: f32 vs bf16");
  EXPECT_FALSE(f32.ToJson().contains("precision"));
  EXPECT_FALSE(DescriptorIdentityToJson(f32.identity()).contains("precision"));
  ASSERT_EQ(bf16.ToJson()["precision"], "bf16");
  EXPECT_EQ(Describer(Describer::OptionsFromJson(bf16.ToJson(), "test"))
                .identity()
                .Difference(bf16.identity()),
            "");
  EXPECT_EQ(DescriptorIdentityFromJson(DescriptorIdentityToJson(bf16.identity()), "test")
                .Difference(bf16.identity()),
            "");
  // The f32 descriptors cached first are not what the bf16 describer returns.
  const Tensor a = f32.DescribeFiles(fx.images), b = bf16.DescribeFiles(fx.images);
  ASSERT_EQ(a.shape(), b.shape());
  bool differs = false;
  for (int64_t i = 0; i < a.size(); ++i) differs |= a.data()[i] != b.data()[i];
  EXPECT_TRUE(differs);
  ExpectBitwiseEqual(bf16.DescribeFiles(fx.images), b);  // now from the cache
}

TEST(DescriberTest, ConcurrentCallsGiveTheSameDescriptors) {
  FacadeFixture fx;
  const Describer describer(fx.Options());
  const Tensor expected = describer.DescribeImages(fx.decoded);
  std::atomic<int> mismatches{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&] {
      for (int k = 0; k < 5; ++k) {
        const Tensor got = describer.DescribeImages(fx.decoded);
        if (got.values() != expected.values()) ++mismatches;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(mismatches.load(), 0);
}

}  // namespace
}  // namespace vprfilter
