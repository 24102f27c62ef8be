// InputGradient against the naive reference gradients and against central finite differences of
// the naive reference layers, per layer type and through small chains with branches; its errors.

#include "vprfilter/network/input_gradient.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>
#include <vector>

#include "net_builder.h"
#include "reference_gradients.h"
#include "reference_layers.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;
using testing::NetBuilder;
using testing::Pooling;
using testing::RandomTensor;
using testing::Rng;
using testing::SeparatedInput;

// f(x) = sum_i w_i y_i(x) with y the reference output, accumulated in double.
double Weighted(const NetworkDef& def, const std::string& output, const Tensor& x,
                const Tensor& w) {
  const Tensor y = testing::RunReference(def, x).at(output);
  double f = 0;
  for (int64_t i = 0; i < y.size(); ++i) f += static_cast<double>(w.data()[i]) * y.data()[i];
  return f;
}

// ||g - fd|| / ||fd|| of InputGradient's gradient g against central differences fd of f at
// every input element; also expects g to equal the naive reference gradient.
double RelativeGradientError(const NetworkDef& def, const std::string& output, int64_t batch,
                             uint64_t seed = 5, float step = 2e-3f) {
  Rng rng(seed);
  Shape shape = def.input_shape;
  shape[0] = batch;
  const Tensor x = SeparatedInput(shape, rng);
  InputGradient gradient(def, output, batch);
  const Tensor y = gradient.Forward(x);
  const Tensor reference = testing::RunReference(def, x).at(output);
  EXPECT_EQ(ShapeToString(y.shape()), ShapeToString(reference.shape()));
  for (int64_t i = 0; i < y.size(); ++i) {
    EXPECT_NEAR(y.data()[i], reference.data()[i], 1e-4 * std::max(1.0f, std::fabs(y.data()[i])))
        << "forward output " << i;
  }
  const Tensor w = RandomTensor(y.shape(), rng);
  const Tensor g = gradient.Backward(w);
  EXPECT_EQ(ShapeToString(g.shape()), ShapeToString(shape));
  // Element by element against the naive backward pass.
  const Tensor naive = testing::RunReferenceGradient(def, x, output, w);
  float largest = 1;
  for (float v : naive.values()) largest = std::max(largest, std::fabs(v));
  for (int64_t i = 0; i < g.size(); ++i) {
    EXPECT_NEAR(g.data()[i], naive.data()[i], 1e-4 * largest) << "gradient element " << i;
  }
  double error = 0, norm = 0;
  Tensor probe = x;
  for (int64_t i = 0; i < x.size(); ++i) {
    probe.data()[i] = x.data()[i] + step;
    const double up = Weighted(def, output, probe, w);
    probe.data()[i] = x.data()[i] - step;
    const double down = Weighted(def, output, probe, w);
    probe.data()[i] = x.data()[i];
    const double fd = (up - down) / (2.0 * static_cast<double>(step));
    error += (g.data()[i] - fd) * (g.data()[i] - fd);
    norm += fd * fd;
  }
  EXPECT_GT(norm, 0) << "the gradient of the test function is zero: the test proves nothing";
  return std::sqrt(error / norm);
}

constexpr double kTolerance = 1e-3;

TEST(InputGradientTest, ConvolutionsPlainStridedPaddedGroupedDilated) {
  ConvolutionParams strided;
  strided.out_channels = 6;
  strided.kernel_h = 3;
  strided.kernel_w = 2;
  strided.stride_h = 2;
  strided.pad_top = 1;
  strided.pad_left = 0;
  strided.pad_bottom = 2;
  strided.pad_right = 1;
  ConvolutionParams grouped;
  grouped.out_channels = 4;
  grouped.kernel_h = grouped.kernel_w = 3;
  grouped.groups = 2;
  grouped.pad_top = grouped.pad_left = grouped.pad_bottom = grouped.pad_right = 1;
  ConvolutionParams dilated;
  dilated.out_channels = 3;
  dilated.kernel_h = dilated.kernel_w = 3;
  dilated.dilation_h = dilated.dilation_w = 2;
  dilated.has_bias = false;
  ConvolutionParams depthwise = grouped;
  depthwise.out_channels = 4;
  depthwise.groups = 4;
  for (const auto& [name, p] :
       std::vector<std::pair<std::string, ConvolutionParams>>{{"strided", strided},
                                                              {"grouped", grouped},
                                                              {"dilated", dilated},
                                                              {"depthwise", depthwise}}) {
    NetBuilder net({1, 4, 7, 6});
    const std::string conv = net.Conv("conv", "data", p);
    EXPECT_LE(RelativeGradientError(net.def(), conv, 2), kTolerance) << name;
  }
}

TEST(InputGradientTest, ReLUsAndClip) {
  NetBuilder net({1, 3, 5, 4});
  const std::string relu = net.ReLU("relu", "data");
  const std::string leaky = net.ReLU("leaky", "data", 0.1f);
  const std::string clip = net.Layer("clip", LayerType::kClip, {"data"}, ClipParams{-0.5f, 1.5f});
  for (const std::string& out : {relu, leaky, clip}) {
    EXPECT_LE(RelativeGradientError(net.def(), out, 2), kTolerance) << out;
  }
}

TEST(InputGradientTest, MaxAndAveragePoolingIncludingCeilRounding) {
  using Divisor = PoolingParams::AverageDivisor;
  PoolingParams global;
  global.method = PoolMethod::kAverage;
  global.global = true;
  const std::vector<PoolingParams> cases = {
      Pooling(PoolMethod::kMax, 3, 2, 0, true),  // Caffe's pool5: ceil-rounded
      Pooling(PoolMethod::kMax, 2, 2, 1, false),
      Pooling(PoolMethod::kAverage, 3, 2, 1, false, Divisor::kExcludePadding),
      Pooling(PoolMethod::kAverage, 3, 1, 1, false, Divisor::kIncludePadding),
      Pooling(PoolMethod::kAverage, 2, 2, 0, true, Divisor::kCaffe),  // no padding: plain
      global};
  for (size_t i = 0; i < cases.size(); ++i) {
    NetBuilder net({1, 3, 7, 8});
    const std::string pool = net.Pool("pool", "data", cases[i]);
    EXPECT_LE(RelativeGradientError(net.def(), pool, 2), kTolerance) << "case " << i;
  }
}

TEST(InputGradientTest, LocalResponseNormalisation) {
  NetBuilder net({1, 7, 4, 3});
  const std::string lrn =
      net.Layer("norm", LayerType::kLRN, {"data"}, LRNParams{5, 0.3f, 0.75f, 2.0f});
  EXPECT_LE(RelativeGradientError(net.def(), lrn, 2), kTolerance);
}

TEST(InputGradientTest, ConcatAddAndAffineWithSharedInputs) {
  // `relu` is read by three layers and `data` by two: their gradients are sums of terms.
  NetBuilder net({1, 4, 6, 6});
  const std::string relu = net.ReLU("relu", "data");
  const std::string a = net.Conv("a", relu, 3, 1);
  const std::string b = net.Conv("b", relu, 5, 3, 1);
  const std::string cat = net.Layer("cat", LayerType::kConcat, {a, b, relu}, ConcatParams{1});
  const std::string affine = net.Affine("affine", cat);  // reads a concat: not folded
  const std::string c = net.Conv("c", affine, 4, 1);
  const std::string sum = net.Layer("sum", LayerType::kAdd, {c, "data"});
  EXPECT_LE(RelativeGradientError(net.def(), cat, 2), kTolerance);
  EXPECT_LE(RelativeGradientError(net.def(), sum, 2), kTolerance);
}

TEST(InputGradientTest, ChainsLikeTheCalibrationTails) {
  // pool -> LRN -> conv -> ReLU -> conv -> ReLU (HybridNet relu2 -> relu5) and a fire module
  // with a pooling in front (SqueezeNet), with folded batch norm and a Dropout alias.
  NetBuilder hybrid({1, 6, 9, 9});
  std::string t = hybrid.Pool("pool2", "data", Pooling(PoolMethod::kMax, 3, 2, 0, true));
  t = hybrid.Layer("norm2", LayerType::kLRN, {t}, LRNParams{5, 1e-2f, 0.75f, 1.0f});
  t = hybrid.ReLU("relu3", hybrid.Conv("conv3", t, 8, 3, 1));
  t = hybrid.ReLU("relu4", hybrid.Affine("bn4", hybrid.Conv("conv4", t, 5, 3, 1)));
  t = hybrid.Layer("drop", LayerType::kDropout, {t});
  EXPECT_LE(RelativeGradientError(hybrid.def(), t, 3), kTolerance);

  NetBuilder fire({1, 8, 9, 9});
  std::string p = fire.Pool("pool", "data", Pooling(PoolMethod::kMax, 3, 2, 0, true));
  std::string squeeze = fire.ReLU("squeeze_relu", fire.Conv("squeeze", p, 3, 1));
  std::string e1 = fire.ReLU("e1_relu", fire.Conv("e1", squeeze, 4, 1));
  std::string e3 = fire.ReLU("e3_relu", fire.Conv("e3", squeeze, 4, 3, 1));
  std::string cat = fire.Layer("concat", LayerType::kConcat, {e1, e3}, ConcatParams{1});
  EXPECT_LE(RelativeGradientError(fire.def(), cat, 2), kTolerance);
}

TEST(InputGradientTest, OutputIsTheInput) {
  NetBuilder net({1, 2, 3, 3});
  net.ReLU("relu", "data");
  InputGradient gradient(net.def(), "data", 1);
  Rng rng(3);
  const Tensor x = RandomTensor({1, 2, 3, 3}, rng);
  EXPECT_EQ(gradient.Forward(x).values(), x.values());
  const Tensor w = RandomTensor({1, 2, 3, 3}, rng);
  EXPECT_EQ(gradient.Backward(w).values(), w.values());
}

TEST(InputGradientTest, ErrorsNameTheLayerAndTheShapes) {
  NetBuilder net({1, 2, 4, 4});
  const std::string relu = net.ReLU("relu", "data");

  EXPECT_THROW(InputGradient(net.def(), "missing", 1), Error);
  EXPECT_THROW(InputGradient(net.def(), relu, 0), Error);
  InputGradient gradient(net.def(), relu, 2);
  EXPECT_EQ(ShapeToString(gradient.output_shape()), ShapeToString(Shape{2, 2, 4, 4}));
  try {
    gradient.Backward(Tensor({2, 2, 4, 4}));
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("Forward first"));
  }
  try {
    gradient.Forward(Tensor({1, 2, 4, 4}));
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("2x2x4x4"));
  }
}

}  // namespace
}  // namespace vprfilter
