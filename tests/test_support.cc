#include "test_support.h"

#include <sys/wait.h>

#include <cstdio>
#include <fstream>
#include <random>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "vprfilter/core/error.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/random_weights.h"

namespace vprfilter::testing {

std::string WriteTestFile(const std::filesystem::path& path, const std::string& content) {
  std::ofstream(path, std::ios::binary) << content;
  return path.string();
}

std::filesystem::path SharedDirIfPresent() {
  const auto dir = SharedDataDir();
  return std::filesystem::is_directory(dir) ? dir : std::filesystem::path();
}

TempDir::TempDir() {
  std::random_device rd;
  const auto base = std::filesystem::temp_directory_path();
  for (;;) {
    path_ = base / ("vprfilter_test_" + std::to_string(rd()));
    if (std::filesystem::create_directory(path_)) break;
  }
}

TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

const char* const kTinyPrototxt = R"(name: "tiny"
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

const char* const kTinyPooledPrototxt = R"(name: "tiny"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 35
input_dim: 35
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
        convolution_param { num_output: 12 kernel_size: 3 } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
layer { name: "pool1" type: "Pooling" bottom: "conv1" top: "pool1"
        pooling_param { pool: MAX kernel_size: 3 stride: 2 } }
layer { name: "conv2" type: "Convolution" bottom: "pool1" top: "conv2"
        convolution_param { num_output: 10 kernel_size: 3 pad: 1 } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
)";

TraverseFiles WriteNoisyTraverse(const std::filesystem::path& dir, int places) {
  std::filesystem::create_directories(dir / "reference");
  std::filesystem::create_directories(dir / "query");
  TraverseFiles files;
  for (int i = 0; i < places; ++i) {
    cv::Mat place(30, 40, CV_8UC3), noise(30, 40, CV_8UC3), query;
    cv::theRNG().state = 7 + i;
    cv::randu(place, cv::Scalar::all(0), cv::Scalar::all(255));
    cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(60));
    cv::add(place, noise, query);
    const std::string name = "img" + std::to_string(i) + ".png";
    files.references.push_back((dir / "reference" / name).string());
    files.queries.push_back((dir / "query" / name).string());
    cv::imwrite(files.references.back(), place);
    cv::imwrite(files.queries.back(), query);
  }
  return files;
}

TinyModelFiles WriteRandomCaffeModel(const std::filesystem::path& dir,
                                     const std::string& prototxt_text, uint64_t seed) {
  TinyModelFiles files{(dir / "tiny.prototxt").string(), (dir / "tiny.caffemodel").string()};
  std::ofstream(files.prototxt) << prototxt_text;
  NetworkDef def = ImportCaffePrototxt(files.prototxt);
  FillRandomWeights(def, seed);
  WriteCaffeModel(def, files.weights);
  return files;
}

std::string ErrorMessageOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

Tensor RandomMatrix(int64_t n, int64_t d, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal;
  Tensor t({n, d});
  for (float& v : t.values()) v = normal(rng);
  return t;
}

CommandResult RunCommand(const std::string& command) {
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  std::string output;
  char buffer[4096];
  while (size_t n = fread(buffer, 1, sizeof(buffer), pipe)) output.append(buffer, n);
  const int status = pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, output};
}

}  // namespace vprfilter::testing
