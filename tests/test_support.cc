#include "test_support.h"

#include <sys/wait.h>

#include <cstdio>
#include <fstream>
#include <random>

#include "vprfilter/core/error.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/random_weights.h"

namespace vprfilter::testing {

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
