#pragma once

// Tiny transformer and residual networks built directly as NetworkDef layers, for the engine's,
// the backward pass's, the filter's and the calibration search's tests (and the token calibration
// benchmark): the one-layer helper MakeLayer, the ONNX-style definition MakeOnnxDef, a seeded
// builder, and with seeded random weights a tiny ViT (patch-embedding convolution -> tokens ->
// class and register tokens -> position embedding -> two pre-LN blocks of single-head attention
// and an MLP) and a tiny residual CNN.

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "vprfilter/network/network_def.h"
#include "vprfilter/network/token_layout.h"

namespace vprfilter::testing {

// The ViT's sizes; the defaults (the tests'): 16 x 16 images in 4 x 4 patches (a 4 x 4 grid), 2
// prefix tokens (class and one register), 12 embedding channels, MLP width 24. (The benchmark
// builds larger ones.)
struct VitSizes {
  int64_t image = 16, patch = 4, prefix = 2, channels = 12, hidden = 24;
  int64_t tokens() const { return prefix + (image / patch) * (image / patch); }
};
inline constexpr int64_t kVitImage = 16;

inline TokenLayout TinyVitLayout(const VitSizes& v = {}) { return TokenLayout{v.prefix, v.patch}; }

// One layer; its source_type is the LayerType's name.
inline LayerDef MakeLayer(const std::string& name, LayerType type, std::vector<std::string> inputs,
                          LayerParams params = {}, std::vector<Tensor> blobs = {}) {
  LayerDef layer;
  layer.name = name;
  layer.source_type = LayerTypeName(type);
  layer.type = type;
  layer.inputs = std::move(inputs);
  layer.params = std::move(params);
  layer.blobs = std::move(blobs);
  return layer;
}

// A network as the ONNX importer makes it, input "data".
inline NetworkDef MakeOnnxDef(const std::string& name, const Shape& input,
                              std::vector<LayerDef> layers) {
  NetworkDef def;
  def.name = name;
  def.input_shape = input;
  def.source_format = ModelFormat::kOnnx;
  def.layers = std::move(layers);
  return def;
}

// Layers with seeded normal random weights (std::mt19937).
class TokenNetBuilder {
 public:
  explicit TokenNetBuilder(uint32_t seed) : rng_(seed) {}

  // Normal values of standard deviation `scale`, or `scale` + that spread with `around`.
  Tensor Random(const Shape& shape, float scale, float around = 0.0f) {
    std::normal_distribution<float> normal(0.0f, 1.0f);
    Tensor t(shape);
    for (float& v : t.values()) v = around + scale * normal(rng_);
    return t;
  }
  const std::string& Add(const std::string& name, LayerType type, std::vector<std::string> inputs,
                         LayerParams params = {}, std::vector<Tensor> blobs = {}) {
    layers_.push_back(
        MakeLayer(name, type, std::move(inputs), std::move(params), std::move(blobs)));
    return layers_.back().name;
  }
  // x (... x in) times an in x out weight plus bias.
  std::string Linear(const std::string& name, const std::string& x, int64_t in, int64_t out) {
    return Add(name, LayerType::kMatMul, {x}, MatMulParams{true},
               {Random({in, out}, 1.0f / std::sqrt(static_cast<float>(in))), Random({out}, 0.1f)});
  }
  std::string LayerNorm(const std::string& name, const std::string& x, int64_t channels) {
    return Add(name, LayerType::kLayerNorm, {x}, LayerNormParams{-1, 1e-5f},
               {Random({channels}, 0.2f, 1.0f), Random({channels}, 0.1f)});
  }
  NetworkDef Def(const std::string& name, const Shape& input) const {
    return MakeOnnxDef(name, input, layers_);
  }

 private:
  std::mt19937 rng_;
  std::vector<LayerDef> layers_;
};

// One pre-LN transformer block on x (N x T x C): x + attention(LN(x)), then + MLP(LN(.)). Its
// output is named `name`.
inline std::string VitBlock(TokenNetBuilder& b, const std::string& name, const std::string& x,
                            const VitSizes& sizes) {
  const int64_t c = sizes.channels;
  const std::string ln1 = b.LayerNorm(name + "/ln1", x, c);
  const std::string q = b.Linear(name + "/q", ln1, c, c);
  const std::string k = b.Linear(name + "/k", ln1, c, c);
  const std::string v = b.Linear(name + "/v", ln1, c, c);
  b.Add(name + "/kt", LayerType::kTranspose, {k}, TransposeParams{{0, 2, 1}});
  b.Add(name + "/scores", LayerType::kMatMul, {q, name + "/kt"}, MatMulParams{});
  b.Add(name + "/scaled", LayerType::kBinary, {name + "/scores"}, BinaryParams{BinaryOp::kMul},
        {Tensor({1}, {1.0f / std::sqrt(static_cast<float>(c))})});
  b.Add(name + "/attn", LayerType::kSoftmax, {name + "/scaled"}, SoftmaxParams{-1, false});
  b.Add(name + "/mixed", LayerType::kMatMul, {name + "/attn", v}, MatMulParams{});
  const std::string proj = b.Linear(name + "/proj", name + "/mixed", c, c);
  const std::string r1 = b.Add(name + "/res1", LayerType::kAdd, {x, proj});
  const std::string ln2 = b.LayerNorm(name + "/ln2", r1, c);
  const std::string fc1 = b.Linear(name + "/fc1", ln2, c, sizes.hidden);
  b.Add(name + "/gelu", LayerType::kUnary, {fc1}, UnaryParams{UnaryOp::kGeluErf});
  const std::string fc2 = b.Linear(name + "/fc2", name + "/gelu", sizes.hidden, c);
  return b.Add(name, LayerType::kAdd, {r1, fc2});
}

// The tiny ViT. Addressable: "patch" (N x 12 x 4 x 4), "tokens" (N x 16 x 12, the patch tokens
// alone), "embed" (the tokens with the prefix and position embedding), "block1", "block2"
// (N x 18 x 12 token tensors), "cls" (N x 12, block 2's class token, selected by a one-hot
// product).
inline NetworkDef TinyVit(uint32_t seed, const VitSizes& sizes = {}) {
  TokenNetBuilder b(seed);
  const int64_t c = sizes.channels, grid = sizes.image / sizes.patch, p = sizes.patch;
  ConvolutionParams patch;
  patch.out_channels = c;
  patch.kernel_h = patch.kernel_w = patch.stride_h = patch.stride_w = p;
  b.Add("patch", LayerType::kConvolution, {"data"}, patch,
        {b.Random({c, 3, p, p}, 0.6f / static_cast<float>(p)), b.Random({c}, 0.1f)});
  b.Add("flat", LayerType::kReshape, {"patch"}, ReshapeParams{{0, c, grid * grid}});
  b.Add("tokens", LayerType::kTranspose, {"flat"}, TransposeParams{{0, 2, 1}});
  b.Add("prefix", LayerType::kConstant, {}, {}, {b.Random({1, sizes.prefix, c}, 0.5f)});
  b.Add("cat", LayerType::kConcat, {"prefix", "tokens"}, ConcatParams{1});
  b.Add("embed", LayerType::kBinary, {"cat"}, BinaryParams{BinaryOp::kAdd},
        {b.Random({1, sizes.tokens(), c}, 0.3f)});
  VitBlock(b, "block1", "embed", sizes);
  VitBlock(b, "block2", "block1", sizes);
  // The class token (token 0) of block 2: (N x C x T) times a one-hot T x 1.
  b.Add("block2/t", LayerType::kTranspose, {"block2"}, TransposeParams{{0, 2, 1}});
  Tensor one_hot({sizes.tokens(), 1}, 0.0f);
  one_hot.values()[0] = 1.0f;
  b.Add("cls/column", LayerType::kMatMul, {"block2/t"}, MatMulParams{}, {one_hot});
  b.Add("cls", LayerType::kReshape, {"cls/column"}, ReshapeParams{{0, c}});
  return b.Def("tiny-vit", {1, 3, sizes.image, sizes.image});
}

// A tiny residual CNN on 3 x image x image (default 20): two plain conv + ReLU layers (`c`
// channels, default 16) "stem" and "stem2", then two basic blocks (conv-ReLU-conv, + the block
// input, ReLU) "block1", "block2", then a strided conv + ReLU "head". Every block input is read by
// the block's first convolution and its residual Add.
inline NetworkDef TinyResNet(uint32_t seed, int64_t c = 16, int64_t image = 20) {
  TokenNetBuilder b(seed);
  auto conv = [&](const std::string& name, const std::string& x, int64_t in, int64_t stride) {
    ConvolutionParams p;
    p.out_channels = c;
    p.kernel_h = p.kernel_w = 3;
    p.stride_h = p.stride_w = stride;
    p.pad_top = p.pad_left = p.pad_bottom = p.pad_right = 1;
    return b.Add(name, LayerType::kConvolution, {x}, p,
                 {b.Random({c, in, 3, 3}, 1.0f / std::sqrt(9.0f * in)), b.Random({c}, 0.1f)});
  };
  auto relu = [&](const std::string& name, const std::string& x) {
    return b.Add(name, LayerType::kReLU, {x}, ReLUParams{});
  };
  relu("stem", conv("stem/conv", "data", 3, 1));
  relu("stem2", conv("stem2/conv", "stem", c, 1));
  std::string x = "stem2";
  for (const std::string block : {"block1", "block2"}) {
    relu(block + "/relu_a", conv(block + "/conv_a", x, c, 1));
    conv(block + "/conv_b", block + "/relu_a", c, 1);
    b.Add(block + "/sum", LayerType::kAdd, {x, block + "/conv_b"});
    x = relu(block, block + "/sum");
  }
  relu("head", conv("head/conv", x, c, 2));
  return b.Def("tiny-resnet", {1, 3, image, image});
}

}  // namespace vprfilter::testing
