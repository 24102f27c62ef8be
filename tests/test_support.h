#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "vprfilter/core/tensor.h"

namespace vprfilter::testing {

// The shared data folder if it exists, else an empty path.
std::filesystem::path SharedDirIfPresent();

// A fresh, empty temporary directory removed when the object goes out of scope.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// Writes `content` to `path` as it is (binary) and returns the path as a string: for the small
// input files tests make (a failed write shows as the reader's error).
std::string WriteTestFile(const std::filesystem::path& path, const std::string& content);

// A two-convolution Caffe network on 32x32 input (conv1 8@3x3/2, relu1, conv2 6@3x3 pad 1,
// relu2) for end-to-end tests.
extern const char* const kTinyPrototxt;

// The same with a max pooling between the convolutions on 35x35 input (conv1 12@3x3, relu1,
// pool1 3/2, conv2 10@3x3 pad 1, relu2): the experiment tests' network.
extern const char* const kTinyPooledPrototxt;

// Writes `prototxt_text` to dir/tiny.prototxt and random weights (FillRandomWeights with `seed`)
// to dir/tiny.caffemodel; returns the two paths.
struct TinyModelFiles {
  std::string prototxt, weights;
};
TinyModelFiles WriteRandomCaffeModel(const std::filesystem::path& dir,
                                     const std::string& prototxt_text, uint64_t seed);

// A traverse of `places` random 40x30 colour images in dir/reference and the same places with
// uniform noise (0..60 added) in dir/query, named img0.png, img1.png, ... (folders created; the
// images depend only on the place index). Returns the file paths in place order.
struct TraverseFiles {
  std::vector<std::string> references, queries;
};
TraverseFiles WriteNoisyTraverse(const std::filesystem::path& dir, int places);

// The message of the vprfilter::Error that `f` throws, or "" when it throws none.
std::string ErrorMessageOf(const std::function<void()>& f);

// An n x d matrix of standard normal values (std::mt19937_64 with `seed`).
Tensor RandomMatrix(int64_t n, int64_t d, uint64_t seed);

// Runs a shell command, returning its exit status and stdout + stderr together.
struct CommandResult {
  int exit_code;
  std::string output;
};
CommandResult RunCommand(const std::string& command);

}  // namespace vprfilter::testing

// Skips the current test with a visible message when ../shared (or a file below it) is absent.
#define VPRFILTER_REQUIRE_SHARED(relative_path)                                           \
  do {                                                                                    \
    const auto vprfilter_shared_ = ::vprfilter::testing::SharedDirIfPresent();            \
    if (vprfilter_shared_.empty() ||                                                      \
        !std::filesystem::exists(vprfilter_shared_ / (relative_path))) {                  \
      GTEST_SKIP() << "shared data not found (" << (relative_path)                        \
                   << " under $VPRFILTER_SHARED or ../shared): integration test skipped"; \
    }                                                                                     \
  } while (0)
