// Load-time fusions of transformer exports: the exact GELU torch.onnx writes as five ops, a layer
// scale folded into the preceding product's weights, a bias written before the product's output,
// the decomposed LayerNorm of older exports and the tanh GELU.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "importers/onnx_model_builder.h"
#include "network/exec_graph.h"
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

// The layer kinds left after load-time folding.
std::vector<LayerType> ExecKinds(const NetworkDef& def) {
  std::vector<LayerType> kinds;
  for (const LayerDef& node : internal::BuildExecGraph(def).nodes) kinds.push_back(node.type);
  return kinds;
}

void ExpectClose(const Tensor& got, const Tensor& want, float tolerance) {
  ASSERT_EQ(got.shape(), want.shape());
  for (int64_t i = 0; i < want.size(); ++i) {
    EXPECT_NEAR(got.data()[i], want.data()[i], tolerance * (1 + std::abs(want.data()[i]))) << i;
  }
}

Tensor Tokens(const Shape& shape) {
  Tensor x(shape);
  for (int64_t i = 0; i < x.size(); ++i)
    x.data()[i] = 0.37f * static_cast<float>((i * 5) % 17) - 2.5f;
  return x;
}

// The LayerNorm torch.onnx wrote before opset 17: mean over the last `dims` dims of `input`,
// centred, squared (Pow 2 or a product), mean, + eps, sqrt, divided, then scale and bias.
struct DecomposedLayerNorm {
  Shape input;
  int dims = 1;
  bool square_as_product = false;
  bool affine = true;
  std::string extra_reader = {};  // a tensor of the pattern read by one more layer: not fused
};

ModelBuilder LayerNormModel(const DecomposedLayerNorm& c, std::vector<float>& scale,
                            std::vector<float>& bias) {
  ModelBuilder b(13, c.input);
  std::vector<int64_t> axes;
  Shape affine_shape;
  const int rank = static_cast<int>(c.input.size());
  for (int d = rank - c.dims; d < rank; ++d) {
    axes.push_back(d - rank);
    affine_shape.push_back(c.input[d]);
  }
  const int64_t n = NumElements(affine_shape);
  scale = Iota(n, 0.5f);
  bias.assign(static_cast<size_t>(n), 0.0f);
  for (int64_t i = 0; i < n; ++i) bias[i] = 0.1f * static_cast<float>(i) - 0.3f;
  b.Floats("two", {}, {2.0f});
  b.Floats("eps", {}, {1e-5f});
  b.Floats("scale", affine_shape, scale);
  b.Floats("bias", affine_shape, bias);
  SetInts(b.Node("ReduceMean", {"data"}, {"mean"}), "axes", axes);
  b.Node("Sub", {"data", "mean"}, {"centred"});
  if (c.square_as_product) {
    b.Node("Mul", {"centred", "centred"}, {"square"});
  } else {
    b.Node("Pow", {"centred", "two"}, {"square"});
  }
  SetInts(b.Node("ReduceMean", {"square"}, {"variance"}), "axes", axes);
  b.Node("Add", {"variance", "eps"}, {"plus_eps"});
  b.Node("Sqrt", {"plus_eps"}, {"deviation"});
  b.Node("Div", {"centred", "deviation"}, {"normalised"});
  if (c.affine) {
    b.Node("Mul", {"normalised", "scale"}, {"scaled"});
    b.Node("Add", {"scaled", "bias"}, {"y"});
  }
  if (!c.extra_reader.empty()) b.Node("Relu", {c.extra_reader}, {"extra"});
  return b;
}

// In double, over the last `dims` dims.
Tensor LayerNormReference(const Tensor& x, int dims, const std::vector<float>& scale,
                          const std::vector<float>& bias, bool affine) {
  int64_t inner = 1;
  for (int d = x.rank() - dims; d < x.rank(); ++d) inner *= x.dim(d);
  Tensor y(x.shape());
  for (int64_t row = 0; row < x.size() / inner; ++row) {
    const float* in = x.data() + row * inner;
    double mean = 0, var = 0;
    for (int64_t i = 0; i < inner; ++i) mean += in[i];
    mean /= static_cast<double>(inner);
    for (int64_t i = 0; i < inner; ++i) var += (in[i] - mean) * (in[i] - mean);
    var /= static_cast<double>(inner);
    for (int64_t i = 0; i < inner; ++i) {
      const double n = (in[i] - mean) / std::sqrt(var + 1e-5);
      y.data()[row * inner + i] = static_cast<float>(affine ? n * scale[i] + bias[i] : n);
    }
  }
  return y;
}

TEST(OnnxFusionTest, DecomposedLayerNormBecomesOneLayer) {
  for (const DecomposedLayerNorm& c :
       {DecomposedLayerNorm{{1, 5, 8}}, DecomposedLayerNorm{{1, 5, 8}, 1, true},
        DecomposedLayerNorm{{1, 3, 4, 6}, 2},
        DecomposedLayerNorm{{1, 8}},  // 2-D: affine per channel
        DecomposedLayerNorm{{1, 5, 8}, 1, false, false}}) {
    SCOPED_TRACE(ShapeToString(c.input) + " over " + std::to_string(c.dims) + " dims" +
                 (c.square_as_product ? ", square as a product" : "") +
                 (c.affine ? "" : ", no affine"));
    std::vector<float> scale, bias;
    ModelBuilder fused = LayerNormModel(c, scale, bias);
    DecomposedLayerNorm blocked = c;
    blocked.extra_reader = "variance";  // read twice: the pattern stays as it is written
    ModelBuilder unfused = LayerNormModel(blocked, scale, bias);
    testing::TempDir dir;
    const NetworkDef def = ImportOnnx(fused.Save(dir, "fused.onnx"));
    const NetworkDef unfused_def = ImportOnnx(unfused.Save(dir, "unfused.onnx"));
    EXPECT_EQ(ExecKinds(def), std::vector<LayerType>{LayerType::kLayerNorm});
    EXPECT_GT(ExecKinds(unfused_def).size(), 5u);
    const std::string out = c.affine ? "y" : "normalised";
    Shape batched = c.input;
    batched[0] = 3;
    const Tensor x = Tokens(batched);
    Network net(def), reference(unfused_def);
    const Tensor got = net.Forward(x, {out}).at(0);
    ExpectClose(got, reference.Forward(x, {out}).at(0), 1e-5f);
    ExpectClose(got, LayerNormReference(x, c.dims, scale, bias, c.affine), 1e-5f);
    // The pattern's tensors name the fused layer.
    EXPECT_THAT(testing::ErrorMessageOf([&] { net.Forward(x, {"deviation"}); }),
                HasSubstr("'deviation' was folded into '" + out + "'"));
  }
}

TEST(OnnxFusionTest, LayerNormOverTheWrongDimsIsNotFused) {
  // The variance over another axis than the mean: not a layer normalisation.
  ModelBuilder b(13, {1, 5, 8});
  b.Floats("two", {}, {2.0f});
  b.Floats("eps", {}, {1e-5f});
  SetInts(b.Node("ReduceMean", {"data"}, {"mean"}), "axes", {-1});
  b.Node("Sub", {"data", "mean"}, {"centred"});
  b.Node("Pow", {"centred", "two"}, {"square"});
  SetInts(b.Node("ReduceMean", {"square"}, {"variance"}), "axes", {1});
  b.Node("Add", {"variance", "eps"}, {"plus_eps"});
  b.Node("Sqrt", {"plus_eps"}, {"deviation"});
  b.Node("Div", {"centred", "deviation"}, {"y"});
  testing::TempDir dir;
  const std::vector<LayerType> kinds = ExecKinds(ImportOnnx(b.Save(dir)));
  EXPECT_EQ(std::count(kinds.begin(), kinds.end(), LayerType::kLayerNorm), 0);
}

// 0.5 * x * (1 + tanh(sqrt(2 / pi) * (x + 0.044715 * x^3))) as exporters write it.
struct TanhGelu {
  bool half_first = false;  // (0.5 * x) * (...) instead of 0.5 * (x * (...))
  bool cube_as_pow = false;
  std::string extra_reader = {};
};

ModelBuilder TanhGeluModel(const TanhGelu& c) {
  ModelBuilder b(13, {1, 4, 6});
  b.Floats("half", {}, {0.5f});
  b.Floats("one", {}, {1.0f});
  b.Floats("three", {}, {3.0f});
  b.Floats("kappa", {}, {0.044715f});
  b.Floats("beta", {}, {static_cast<float>(std::sqrt(2.0 / 3.14159265358979323846))});
  if (c.cube_as_pow) {
    b.Node("Pow", {"data", "three"}, {"cube"});
  } else {
    b.Node("Mul", {"data", "data"}, {"square"});
    b.Node("Mul", {"data", "square"}, {"cube"});
  }
  b.Node("Mul", {"kappa", "cube"}, {"kappa_cube"});
  b.Node("Add", {"data", "kappa_cube"}, {"inner"});
  b.Node("Mul", {"beta", "inner"}, {"scaled"});
  b.Node("Tanh", {"scaled"}, {"tanh"});
  b.Node("Add", {"one", "tanh"}, {"plus_one"});
  if (c.half_first) {
    b.Node("Mul", {"data", "half"}, {"half_x"});
    b.Node("Mul", {"half_x", "plus_one"}, {"y"});
  } else {
    b.Node("Mul", {"data", "plus_one"}, {"product"});
    b.Node("Mul", {"half", "product"}, {"y"});
  }
  if (!c.extra_reader.empty()) b.Node("Relu", {c.extra_reader}, {"extra"});
  return b;
}

TEST(OnnxFusionTest, TanhGeluBecomesOneLayer) {
  for (const TanhGelu& c :
       {TanhGelu{}, TanhGelu{true}, TanhGelu{false, true}, TanhGelu{true, true}}) {
    SCOPED_TRACE(std::string(c.half_first ? "(0.5 x) (...)" : "0.5 (x (...))") +
                 (c.cube_as_pow ? ", Pow 3" : ", x * x * x"));
    TanhGelu blocked = c;
    blocked.extra_reader = "tanh";
    testing::TempDir dir;
    const NetworkDef def = ImportOnnx(TanhGeluModel(c).Save(dir, "fused.onnx"));
    const NetworkDef unfused_def = ImportOnnx(TanhGeluModel(blocked).Save(dir, "unfused.onnx"));
    const std::vector<LayerType> kinds = ExecKinds(def);
    ASSERT_EQ(kinds, std::vector<LayerType>{LayerType::kUnary});
    EXPECT_EQ(std::get<UnaryParams>(internal::BuildExecGraph(def).nodes[0].params).op,
              UnaryOp::kGeluTanh);
    EXPECT_GT(ExecKinds(unfused_def).size(), 5u);
    const Tensor x = Tokens({2, 4, 6});
    Network net(def), reference(unfused_def);
    const Tensor got = net.Forward(x, {"y"}).at(0);
    ExpectClose(got, reference.Forward(x, {"y"}).at(0), 1e-5f);
    Tensor formula(x.shape());
    for (int64_t i = 0; i < x.size(); ++i) {
      const double v = x.data()[i];
      formula.data()[i] = static_cast<float>(
          0.5 * v *
          (1 + std::tanh(std::sqrt(2.0 / 3.14159265358979323846) * (v + 0.044715 * v * v * v))));
    }
    ExpectClose(got, formula, 1e-5f);
  }
}

}  // namespace
}  // namespace vprfilter
