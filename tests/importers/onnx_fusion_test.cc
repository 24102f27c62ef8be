// Load-time fusions of transformer exports: the exact GELU torch.onnx writes as five ops, a layer
// scale folded into the preceding product's weights, a bias written before the product's output.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "importers/onnx_model_builder.h"
#include "vprfilter/core/error.h"
#include "vprfilter/importers/onnx_importer.h"
#include "vprfilter/network/network.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;

// tokens (N x 3 x 4) -> MatMul W + b (bias first, as DINOv2 writes it) -> GELU as
// 0.5 * (x * (1 + erf(x / sqrt(2)))) -> MatMul V + c -> layer scale g.
ModelBuilder Mlp() {
  ModelBuilder b(17, {1, 3, 4});
  b.Floats("w", {4, 5}, Iota(20, -10.0f));
  b.Floats("b", {5}, {0.1f, -0.2f, 0.3f, -0.4f, 0.5f});
  b.Floats("v", {5, 4}, Iota(20, -9.5f));
  b.Floats("c", {4}, {1, 2, 3, 4});
  b.Floats("g", {4}, {0.5f, -1, 2, 0.25f});
  b.Floats("sqrt2", {}, {std::sqrt(2.0f)});
  b.Floats("one", {}, {1.0f});
  b.Floats("half", {}, {0.5f});
  b.Node("MatMul", {"data", "w"}, {"fc1"});
  b.Node("Add", {"b", "fc1"}, {"fc1_bias"});
  b.Node("Div", {"fc1_bias", "sqrt2"}, {"scaled"});
  b.Node("Erf", {"scaled"}, {"erf"});
  b.Node("Add", {"erf", "one"}, {"plus_one"});
  b.Node("Mul", {"fc1_bias", "plus_one"}, {"product"});
  b.Node("Mul", {"product", "half"}, {"gelu"});
  b.Node("MatMul", {"gelu", "v"}, {"fc2"});
  b.Node("Add", {"fc2", "c"}, {"fc2_bias"});
  b.Node("Mul", {"fc2_bias", "g"}, {"scaled_out"});
  return b;
}

// The same MLP in plain loops.
std::vector<float> Reference(const Tensor& x) {
  const std::vector<float> w = Iota(20, -10.0f), v = Iota(20, -9.5f);
  const std::vector<float> b = {0.1f, -0.2f, 0.3f, -0.4f, 0.5f}, c = {1, 2, 3, 4},
                           g = {0.5f, -1, 2, 0.25f};
  std::vector<float> out;
  for (int64_t row = 0; row < x.size() / 4; ++row) {
    std::vector<double> hidden(5);
    for (int j = 0; j < 5; ++j) {
      double s = b[j];
      for (int k = 0; k < 4; ++k) s += x.data()[row * 4 + k] * w[k * 5 + j];
      hidden[j] = 0.5 * s * (1 + std::erf(s / std::sqrt(2.0)));
    }
    for (int j = 0; j < 4; ++j) {
      double s = c[j];
      for (int k = 0; k < 5; ++k) s += hidden[k] * v[k * 4 + j];
      out.push_back(static_cast<float>(s * g[j]));
    }
  }
  return out;
}

TEST(OnnxFusionTest, GeluLayerScaleAndLeadingBiasAreFused) {
  ModelBuilder b = Mlp();
  testing::TempDir dir;
  Network net(ImportOnnx(b.Save(dir)));
  // Two products remain, the GELU between them, everything else folded into them.
  int computing = 0;
  for (const LayerInfo& info : net.Layers()) {
    if (info.name != net.input_name() && info.folded_into.empty()) ++computing;
  }
  EXPECT_EQ(computing, 3);
  EXPECT_THAT(net.Layers(), ::testing::Contains(::testing::Field(&LayerInfo::name, "gelu")));
  Tensor x({2, 3, 4});
  for (int64_t i = 0; i < x.size(); ++i) x.data()[i] = 0.05f * static_cast<float>(i) - 0.6f;
  const std::vector<Tensor> out = net.Forward(x, {"gelu", "scaled_out"});
  const std::vector<float> expected = Reference(x);
  ASSERT_EQ(out[1].size(), static_cast<int64_t>(expected.size()));
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_NEAR(out[1].data()[i], expected[i], 1e-3f * (1 + std::abs(expected[i]))) << i;
  }
  // A fused tensor names what to ask for instead.
  try {
    net.Forward(x, {"erf"});
    ADD_FAILURE() << "no error for a fused tensor";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("'erf' was folded into 'gelu'"));
  }
}

TEST(OnnxFusionTest, AnErfWithAnotherReaderIsNotFused) {
  ModelBuilder b = Mlp();
  b.Node("Relu", {"erf"}, {"erf_reader"});  // erf is read twice: the pattern must stay
  testing::TempDir dir;
  Network net(ImportOnnx(b.Save(dir)));
  const std::vector<Tensor> out = net.Forward(Tensor({1, 3, 4}, 0.1f), {"erf", "scaled_out"});
  EXPECT_EQ(out[0].shape(), (Shape{1, 3, 5}));
  const std::vector<float> expected = Reference(Tensor({1, 3, 4}, 0.1f));
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_NEAR(out[1].data()[i], expected[i], 1e-3f * (1 + std::abs(expected[i]))) << i;
  }
}

}  // namespace
}  // namespace vprfilter
