#include "fuzz_support.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>

#include <filesystem>
#include <fstream>

#include "vprfilter/network/network.h"
#include "vprfilter/network/random_weights.h"

namespace vprfilter::fuzz {
namespace {

// Sizes the exercise stays under, so that one input costs milliseconds, not seconds.
constexpr int64_t kMaxActivations = 1 << 22;  // floats over all layers' outputs
constexpr int64_t kMaxWeights = 1 << 24;      // floats of weights random weights would create

int64_t Elements(const Shape& shape) {
  int64_t n = 1;
  for (int64_t d : shape) {
    if (d <= 0 || n > kMaxActivations / d) return kMaxActivations + 1;
    n *= d;
  }
  return n;
}

// The weights FillRandomWeights would allocate for `def` at `shapes`, capped.
int64_t RandomWeightElements(const NetworkDef& def, const std::vector<Shape>& shapes) {
  int64_t total = 0;
  for (size_t i = 0; i < def.layers.size(); ++i) {
    const LayerDef& layer = def.layers[i];
    if (layer.inputs.empty()) continue;
    const int index = def.FindLayer(layer.inputs[0]);
    const Shape& in = shapes.at(index < 0 ? 0 : index + 1);
    Shape weights;
    if (const auto* conv = std::get_if<ConvolutionParams>(&layer.params)) {
      if (in.size() < 2 || conv->groups <= 0) return kMaxWeights + 1;
      weights = {conv->out_channels, in[1] / conv->groups, conv->kernel_h, conv->kernel_w};
    } else if (const auto* fc = std::get_if<InnerProductParams>(&layer.params)) {
      int64_t features = 1;
      for (size_t d = 1; d < in.size(); ++d) features = Elements({features, in[d]});
      weights = {fc->out_features, features};
    } else if (layer.type == LayerType::kChannelAffine && in.size() >= 2) {
      weights = {2, in[1]};
    } else {
      continue;
    }
    int64_t n = 1;
    for (int64_t d : weights) {
      if (d <= 0 || n > kMaxWeights / d) return kMaxWeights + 1;
      n *= d;
    }
    total += n;
    if (total > kMaxWeights) return total;
  }
  return total;
}

}  // namespace

const char* const kCaffemodelPrototxt = R"(name: "fuzz"
input: "data"
input_shape { dim: 1 dim: 3 dim: 16 dim: 16 }
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
  convolution_param { num_output: 4 kernel_size: 3 stride: 1 pad: 1 } }
layer { name: "bn1" type: "BatchNorm" bottom: "conv1" top: "conv1" }
layer { name: "scale1" type: "Scale" bottom: "conv1" top: "conv1" scale_param { bias_term: true } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
layer { name: "pool1" type: "Pooling" bottom: "conv1" top: "pool1"
  pooling_param { pool: MAX kernel_size: 2 stride: 2 } }
layer { name: "norm1" type: "LRN" bottom: "pool1" top: "norm1" lrn_param { local_size: 3 } }
layer { name: "conv2" type: "Convolution" bottom: "norm1" top: "conv2"
  convolution_param { num_output: 4 kernel_size: 3 group: 2 } }
layer { name: "fc" type: "InnerProduct" bottom: "conv2" top: "fc"
  inner_product_param { num_output: 5 } }
)";

bool Tracing() {
  static const bool tracing = [] {
    const char* value = std::getenv("VPRFILTER_FUZZ_TRACE");
    return value != nullptr && std::string(value) == "1";
  }();
  return tracing;
}

void Trace(const std::string& what) { std::fprintf(stderr, "fuzz: %s\n", what.c_str()); }

std::string WriteInput(const uint8_t* data, size_t size, const std::string& suffix) {
  static const std::filesystem::path dir = [] {
    const std::filesystem::path d =
        std::filesystem::temp_directory_path() / ("vprfilter_fuzz_" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  const std::string path = (dir / ("input" + suffix)).string();
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return path;
}

void ExerciseNetwork(NetworkDef def, bool fill_random_weights) {
  if (def.layers.empty() || def.input_shape.size() != 4) {
    InferShapes(def, def.input_shape);
    return;
  }
  // The declared input first (if small), then smaller squares: the first whose shapes infer and
  // whose sizes stay in budget is run.
  const Shape declared = {1, def.input_shape[1], def.input_shape[2], def.input_shape[3]};
  std::vector<Shape> inputs;
  if (Elements(declared) <= 3 * 64 * 64) inputs.push_back(declared);
  for (int64_t side : {64, 32, 16}) inputs.push_back({1, def.input_shape[1], side, side});
  for (const Shape& input : inputs) {
    if (input[1] <= 0 || input[1] > 64) break;
    std::vector<Shape> shapes;
    try {
      shapes = InferShapes(def, input);
    } catch (const Error&) {
      continue;
    }
    int64_t activations = 0;
    for (const Shape& s : shapes) activations += Elements(s);
    if (activations > kMaxActivations) continue;
    if (fill_random_weights && RandomWeightElements(def, shapes) > kMaxWeights) continue;
    def.input_shape = input;
    if (fill_random_weights) FillRandomWeights(def, 1);
    Network network(std::move(def), NetworkOptions{1});
    Tensor image(input);
    for (int64_t i = 0; i < image.size(); ++i) image.data()[i] = static_cast<float>(i % 7) - 3.0f;
    const Tensor out = network.Forward(image, {network.def().layers.back().name})[0];
    if (Tracing()) {
      Trace("forward pass of " + std::to_string(network.def().layers.size()) + " layers on " +
            ShapeToString(input) + " -> " + ShapeToString(out.shape()));
    }
    return;
  }
  if (Tracing()) Trace("parsed, but no small input fits the network: no forward pass");
}

}  // namespace vprfilter::fuzz
