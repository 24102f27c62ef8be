#include "vprfilter/descriptors/descriptor_cache.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/random_weights.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;

constexpr const char* kPrototxt = R"(name: "tiny"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 32
input_dim: 32
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
        convolution_param { num_output: 8 kernel_size: 3 stride: 2 } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
layer { name: "conv2" type: "Convolution" bottom: "conv1" top: "conv2"
        convolution_param { num_output: 6 kernel_size: 3 pad: 1 } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
)";

void WriteImage(const fs::path& path, int seed) {
  cv::Mat image(40, 50, CV_8UC3);
  cv::theRNG().state = seed;
  cv::randu(image, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::imwrite(path.string(), image);
}

bool SameBits(const Tensor& a, const Tensor& b) {
  return a.shape() == b.shape() && std::memcmp(a.data(), b.data(), sizeof(float) * a.size()) == 0;
}

bool SameRow(const Tensor& a, const Tensor& b, int64_t row) {
  const int64_t d = a.dim(1);
  return std::memcmp(a.data() + row * d, b.data() + row * d, sizeof(float) * d) == 0;
}

// Cache entries (per-image .npy files) below `dir`.
int CountEntries(const fs::path& dir) {
  if (!fs::exists(dir)) return 0;
  int n = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir)) n += e.path().extension() == ".npy";
  return n;
}

int CountFolders(const fs::path& dir) {
  if (!fs::exists(dir)) return 0;
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += e.is_directory();
  return n;
}

class DescriptorCacheTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string prototxt = (tmp_ / "tiny.prototxt").string();
    std::ofstream(prototxt) << kPrototxt;
    def_ = ImportCaffePrototxt(prototxt);
    FillRandomWeights(def_, 3);
    fs::create_directory(tmp_ / "images");
    for (int i : {1, 2, 10}) {
      images_.push_back((tmp_ / "images" / ("Image" + std::to_string(i) + ".png")).string());
      WriteImage(images_.back(), 1000 + i);
    }
    preprocessing_.width = 32;
    preprocessing_.height = 32;
    options_.layer = "relu2";
    options_.batch_size = 2;
    cache_.dir = (tmp_ / "cache").string();
  }
  Network MakeNetwork(uint64_t seed) {
    NetworkDef def = def_;
    FillRandomWeights(def, seed);
    return Network(def);
  }
  Tensor Cached(Network& net, const std::string& key = "w1", std::vector<size_t>* calls = nullptr) {
    return DescribeImagesCached(net, preprocessing_, images_, options_, key, cache_,
                                [&](size_t done) {
                                  if (calls) calls->push_back(done);
                                });
  }

  testing::TempDir tmp_;
  NetworkDef def_;
  std::vector<std::string> images_;
  PreprocessOptions preprocessing_;
  DescribeImagesOptions options_;
  DescriptorCacheOptions cache_;
};

TEST_F(DescriptorCacheTest, IdenticalToUncachedAndSecondRunReadsTheCache) {
  Network net = MakeNetwork(3);
  const Tensor fresh = DescribeImages(net, preprocessing_, images_, options_);
  std::vector<size_t> calls;
  EXPECT_TRUE(SameBits(Cached(net, "w1", &calls), fresh));
  EXPECT_EQ(calls, (std::vector<size_t>{2, 3}));
  EXPECT_EQ(CountEntries(cache_.dir), 3);
  EXPECT_EQ(CountFolders(cache_.dir), 1);
  // Other weights under the same model key: the network is not consulted, the cache answers.
  Network other = MakeNetwork(4);
  ASSERT_FALSE(SameBits(DescribeImages(other, preprocessing_, images_, options_), fresh));
  calls.clear();
  EXPECT_TRUE(SameBits(Cached(other, "w1", &calls), fresh));
  EXPECT_EQ(calls, (std::vector<size_t>{3}));
}

TEST_F(DescriptorCacheTest, ChangedImageFileIsRecomputedAlone) {
  Network net = MakeNetwork(3);
  const Tensor first = Cached(net);
  WriteImage(images_[1], 77);  // same name, new content; make sure the mtime moves
  fs::last_write_time(images_[1], fs::last_write_time(images_[1]) + std::chrono::seconds(5));
  Network other = MakeNetwork(4);
  std::vector<size_t> calls;
  const Tensor second = Cached(other, "w1", &calls);
  const Tensor expected = DescribeImages(other, preprocessing_, images_, options_);
  EXPECT_TRUE(SameRow(second, first, 0));
  EXPECT_TRUE(SameRow(second, first, 2));
  EXPECT_TRUE(SameRow(second, expected, 1));
  EXPECT_FALSE(SameRow(second, first, 1));
  EXPECT_EQ(calls, (std::vector<size_t>{2, 3}));  // 2 cached, then the batch of one
  EXPECT_EQ(CountEntries(cache_.dir), 4);
}

TEST_F(DescriptorCacheTest, DisabledCacheWritesNothing) {
  Network net = MakeNetwork(3);
  cache_.enabled = false;
  const Tensor fresh = DescribeImages(net, preprocessing_, images_, options_);
  EXPECT_TRUE(SameBits(Cached(net), fresh));
  EXPECT_FALSE(fs::exists(cache_.dir));
}

TEST_F(DescriptorCacheTest, KeyChangesWithLayerFilterPreprocessingAndWeights) {
  Network net = MakeNetwork(3);
  Cached(net);
  options_.layer = "conv2";  // same shape as relu2
  Cached(net);
  EXPECT_EQ(CountFolders(cache_.dir), 2);
  options_.zeroings = {{"relu1", {3, 1}}};
  const Tensor filtered = Cached(net);
  EXPECT_EQ(CountFolders(cache_.dir), 3);
  options_.zeroings = {{"relu1", {1, 3}}};  // the same filter: the same folder
  EXPECT_TRUE(SameBits(Cached(net), filtered));
  EXPECT_EQ(CountFolders(cache_.dir), 3);
  options_.zeroings = {{"relu1", {1, 4}}};
  Cached(net);
  EXPECT_EQ(CountFolders(cache_.dir), 4);
  preprocessing_.resize = ResizeMethod::kArea;
  Cached(net);
  EXPECT_EQ(CountFolders(cache_.dir), 5);
  Cached(net, "w2");
  EXPECT_EQ(CountFolders(cache_.dir), 6);
  EXPECT_EQ(CountEntries(cache_.dir), 18);
}

TEST_F(DescriptorCacheTest, CorruptEntryIsRecomputedAndOverwritten) {
  Network net = MakeNetwork(3);
  const Tensor fresh = Cached(net);
  std::optional<fs::path> entry;
  for (const auto& e : fs::recursive_directory_iterator(cache_.dir)) {
    if (e.path().extension() == ".npy") entry = e.path();
  }
  ASSERT_TRUE(entry);
  std::ofstream(*entry, std::ios::trunc) << "not an npy file";
  // The warning goes to the callback; the library prints nothing.
  std::vector<std::string> warnings;
  cache_.warning = [&](const std::string& m) { warnings.push_back(m); };
  ::testing::internal::CaptureStderr();
  EXPECT_TRUE(SameBits(Cached(net), fresh));
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_THAT(warnings[0], ::testing::HasSubstr("corrupt descriptor cache entry"));
  EXPECT_THAT(warnings[0], ::testing::HasSubstr(entry->string()));
  const Tensor row = ReadNpy(entry->string());
  EXPECT_EQ(row.shape(), (Shape{1, fresh.dim(1)}));
  // A well-formed entry of the wrong length is ignored too.
  WriteNpy(entry->string(), Tensor({1, 3}));
  warnings.clear();
  EXPECT_TRUE(SameBits(Cached(net), fresh));
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_THAT(warnings[0], ::testing::HasSubstr("wrong shape"));
}

TEST_F(DescriptorCacheTest, RefusesACacheInsideTheSharedDataFolder) {
  const char* old = std::getenv("VPRFILTER_SHARED");
  const std::optional<std::string> saved = old ? std::optional<std::string>(old) : std::nullopt;
  const fs::path shared = tmp_ / "shared";
  fs::create_directory(shared);
  setenv("VPRFILTER_SHARED", shared.c_str(), 1);
  Network net = MakeNetwork(3);
  for (const fs::path& dir : {shared, shared / "cache"}) {
    cache_.dir = dir.string();
    try {
      Cached(net);
      ADD_FAILURE() << "no error for " << dir;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(shared.string()), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(CountEntries(shared), 0);
  cache_.dir = (tmp_ / "sharedX").string();  // a sibling with a common prefix is fine
  Cached(net);
  if (saved) {
    setenv("VPRFILTER_SHARED", saved->c_str(), 1);
  } else {
    unsetenv("VPRFILTER_SHARED");
  }
}

TEST(DescriptorCacheDir, DefaultFollowsXdgThenHome) {
  const char* xdg = std::getenv("XDG_CACHE_HOME");
  const std::optional<std::string> saved = xdg ? std::optional<std::string>(xdg) : std::nullopt;
  setenv("XDG_CACHE_HOME", "/tmp/xdg", 1);
  EXPECT_EQ(DefaultDescriptorCacheDir(), "/tmp/xdg/vprfilter");
  unsetenv("XDG_CACHE_HOME");
  const char* home = std::getenv("HOME");
  if (home) {
    EXPECT_EQ(DefaultDescriptorCacheDir(), std::string(home) + "/.cache/vprfilter");
  }
  if (saved) setenv("XDG_CACHE_HOME", saved->c_str(), 1);
}

}  // namespace
}  // namespace vprfilter
