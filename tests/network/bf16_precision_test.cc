// NetworkOptions::precision: bf16 products against the f32 reference on a small CNN (convolutions,
// a fire-module concatenation computed per part, an inner product) and a small transformer block
// (layer norm, weight products with a fused GELU, attention products of two activations). bf16
// keeps 8 significant bits, so every output must be within 2e-2 of the f32 one relative to the
// f32 output's largest magnitude, and must differ from it somewhere (bf16 kernels did run).
// f32-winograd on the CNN: within 1e-4, and different somewhere (Winograd ran).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "net_builder.h"
#include "transformer_test_nets.h"
#include "vprfilter/core/error.h"
#include "vprfilter/network/network.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;
using testing::MakeLayer;
using testing::MakeOnnxDef;
using testing::NetBuilder;
using testing::RandomTensor;
using testing::Rng;

constexpr float kTolerance = 2e-2f;  // of the f32 output's largest magnitude

NetworkOptions Bf16() {
  NetworkOptions o;
  o.precision = ComputePrecision::kBFloat16;
  return o;
}

// max |bf16 - f32| / max |f32| and whether any element differs.
void ExpectCloseButNotEqual(const Tensor& bf16, const Tensor& f32, const std::string& what,
                            float tolerance) {
  ASSERT_EQ(bf16.shape(), f32.shape()) << what;
  float scale = 0, worst = 0;
  bool differs = false;
  for (int64_t i = 0; i < f32.size(); ++i) {
    scale = std::max(scale, std::fabs(f32.data()[i]));
    worst = std::max(worst, std::fabs(bf16.data()[i] - f32.data()[i]));
    differs = differs || bf16.data()[i] != f32.data()[i];
  }
  ASSERT_GT(scale, 0.0f) << what;
  EXPECT_LE(worst / scale, tolerance) << what;
  EXPECT_TRUE(differs) << what << ": the output is bit-identical to f32 (the mode not engaged)";
}

void CompareOutputs(const NetworkDef& def, const Shape& image,
                    const std::vector<std::string>& outputs, NetworkOptions options = Bf16(),
                    float tolerance = kTolerance) {
  Network f32(def);
  Network bf16(def, options);
  Rng rng(11);
  for (int64_t batch : {1, 3}) {
    Shape shape = image;
    shape[0] = batch;
    const Tensor x = RandomTensor(shape, rng);
    const std::vector<Tensor> want = f32.Forward(x, outputs);
    const std::vector<Tensor> got = bf16.Forward(x, outputs);
    for (size_t k = 0; k < outputs.size(); ++k) {
      ExpectCloseButNotEqual(got[k], want[k], outputs[k] + " at batch " + std::to_string(batch),
                             tolerance);
    }
  }
}

TEST(ComputePrecision, NamesRoundTrip) {
  for (ComputePrecision p : {ComputePrecision::kFloat32, ComputePrecision::kBFloat16,
                             ComputePrecision::kFloat32Winograd}) {
    EXPECT_EQ(ComputePrecisionFromString(ToString(p)), p);
  }
  EXPECT_STREQ(ToString(ComputePrecision::kBFloat16), "bf16");
  EXPECT_STREQ(ToString(ComputePrecision::kFloat32Winograd), "f32-winograd");
  EXPECT_THAT([] { ComputePrecisionFromString("fp16"); },
              ::testing::ThrowsMessage<Error>(
                  HasSubstr("precision 'fp16': expected f32, bf16 or f32-winograd")));
  EXPECT_EQ(NetworkOptions{}.precision, ComputePrecision::kFloat32);
}

TEST(ComputePrecision, Float32IsTheDefaultAndUnchanged) {
  NetBuilder b({1, 3, 12, 12});
  b.ReLU("relu1", b.Conv("conv1", "data", 8, 3, 1));
  b.InnerProduct("fc", "relu1", 5);
  NetworkOptions explicit_f32;
  explicit_f32.precision = ComputePrecision::kFloat32;
  Network by_default(b.def()), explicitly(b.def(), explicit_f32);
  Rng rng(2);
  const Tensor x = RandomTensor({2, 3, 12, 12}, rng);
  const Tensor a = by_default.Forward(x, {"fc"})[0], c = explicitly.Forward(x, {"fc"})[0];
  ASSERT_EQ(a.shape(), c.shape());
  EXPECT_TRUE(std::equal(a.data(), a.data() + a.size(), c.data()));
}

TEST(ComputePrecision, WithoutBf16HardwareItIsAnErrorNamingTheField) {
  if (CpuSupportsBFloat16()) GTEST_SKIP() << "this CPU has bf16 products; the error cannot occur";
  NetBuilder b({1, 3, 8, 8});
  b.Conv("conv1", "data", 4, 3);
  EXPECT_THAT([&] { Network net(b.def(), Bf16()); },
              ::testing::ThrowsMessage<Error>(HasSubstr("NetworkOptions::precision bf16")));
}

TEST(ComputePrecision, Bf16ConvNetIsCloseToFloat32) {
  if (!CpuSupportsBFloat16()) {
    GTEST_SKIP() << "this CPU has no native bf16 (oneDNN avx512_core_bf16); bf16 is refused";
  }
  NetBuilder b({1, 3, 20, 20});
  b.ReLU("relu1", b.Conv("conv1", "data", 16, 3, 1));
  b.ReLU("squeeze", b.Conv("conv_squeeze", "relu1", 8, 1));
  b.ReLU("e1", b.Conv("conv_e1", "squeeze", 16, 1));
  b.ReLU("e3", b.Conv("conv_e3", "squeeze", 16, 3, 1));
  b.Layer("fire", LayerType::kConcat, {"e1", "e3"}, ConcatParams{1});
  b.ReLU("relu2", b.Conv("conv2", "fire", 32, 3, 0, 2));  // reads the concatenation per part
  PoolingParams pool;
  pool.kernel_h = pool.kernel_w = 3;
  pool.stride_h = pool.stride_w = 2;
  b.Pool("pool", "relu2", pool);
  b.InnerProduct("fc", "pool", 10);
  CompareOutputs(b.def(), {1, 3, 20, 20}, {"relu1", "relu2", "fc"});
}

// 3x3 stride-1 convolutions of 16 and 32 channels (Winograd's), a residual Add fused into one of
// them, and a strided and a 1x1 convolution that stay direct.
TEST(ComputePrecision, WinogradConvNetIsCloseToFloat32) {
  NetBuilder b({1, 16, 20, 20});
  b.ReLU("relu1", b.Conv("conv1", "data", 32, 3, 1));
  b.ReLU("relu2", b.Conv("conv2", "relu1", 32, 3, 1));
  b.Layer("res", LayerType::kAdd, {b.Conv("conv3", "relu2", 32, 3, 1), "relu1"});
  b.ReLU("relu3", b.Conv("conv4", "res", 16, 3, 0, 2));
  b.Conv("conv5", "relu3", 16, 1);
  NetworkOptions winograd;
  winograd.precision = ComputePrecision::kFloat32Winograd;
  CompareOutputs(b.def(), {1, 16, 20, 20}, {"relu1", "res", "conv5"}, winograd, 1e-4f);
}

TEST(ComputePrecision, Bf16TransformerBlockIsCloseToFloat32) {
  if (!CpuSupportsBFloat16()) {
    GTEST_SKIP() << "this CPU has no native bf16 (oneDNN avx512_core_bf16); bf16 is refused";
  }
  const int64_t tokens = 9, width = 32, hidden = 64;
  Rng rng(4);
  const float w_bound = 1.0f / std::sqrt(static_cast<float>(width));
  const float h_bound = 1.0f / std::sqrt(static_cast<float>(hidden));
  const NetworkDef def = MakeOnnxDef(
      "bf16-transformer", {1, tokens, width},
      {
          MakeLayer("ln", LayerType::kLayerNorm, {"data"}, LayerNormParams{-1, 1e-6f},
                    {RandomTensor({width}, rng, 0.5f, 1.5f), RandomTensor({width}, rng)}),
          MakeLayer(
              "q", LayerType::kMatMul, {"ln"}, MatMulParams{true},
              {RandomTensor({width, width}, rng, -w_bound, w_bound), RandomTensor({width}, rng)}),
          MakeLayer("kt", LayerType::kTranspose, {"ln"}, TransposeParams{{0, 2, 1}}),
          MakeLayer("scores", LayerType::kMatMul, {"q", "kt"}, MatMulParams{}),
          MakeLayer("attention", LayerType::kSoftmax, {"scores"}, SoftmaxParams{-1, false}),
          MakeLayer("mixed", LayerType::kMatMul, {"attention", "ln"}, MatMulParams{}),
          MakeLayer("residual", LayerType::kAdd, {"data", "mixed"}),
          MakeLayer(
              "fc1", LayerType::kMatMul, {"residual"}, MatMulParams{true},
              {RandomTensor({width, hidden}, rng, -w_bound, w_bound), RandomTensor({hidden}, rng)}),
          MakeLayer("gelu", LayerType::kUnary, {"fc1"}, UnaryParams{UnaryOp::kGeluErf}),
          MakeLayer(
              "fc2", LayerType::kMatMul, {"gelu"}, MatMulParams{true},
              {RandomTensor({hidden, width}, rng, -h_bound, h_bound), RandomTensor({width}, rng)}),
      });
  CompareOutputs(def, def.input_shape, {"scores", "mixed", "fc2"});
}

}  // namespace
}  // namespace vprfilter
