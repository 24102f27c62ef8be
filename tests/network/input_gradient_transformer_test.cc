// InputGradient on the transformer and head layers (N-D tensors): its forward pass against the
// engine's, its gradient against central finite differences of the engine's forward pass, per
// layer kind and through the tiny ViT and ResNet of the calibration tests.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "net_builder.h"
#include "test_support.h"
#include "transformer_test_nets.h"
#include "vprfilter/core/error.h"
#include "vprfilter/network/input_gradient.h"
#include "vprfilter/network/network.h"

namespace vprfilter {
namespace {

using testing::MakeLayer;
using testing::RandomTensor;
using testing::Rng;
using testing::SeparatedInput;

// Finite differences of float32 forward passes (in double sums of float outputs): rounding adds
// about 1e-4 of relative error at this step, truncation about as much.
constexpr float kStep = 1e-2f;
constexpr double kTolerance = 2e-3;

NetworkDef Def(const Shape& input, std::vector<LayerDef> layers) {
  return testing::MakeOnnxDef("gradient-test", input, std::move(layers));
}

// f(x) = sum_i w_i y_i(x) with y the engine's output, summed in double.
double Weighted(Network& network, const std::string& output, const Tensor& x, const Tensor& w) {
  const Tensor y = network.Forward(x, {output})[0];
  double f = 0;
  for (int64_t i = 0; i < y.size(); ++i) f += static_cast<double>(w.data()[i]) * y.data()[i];
  return f;
}

// ||g - fd|| / ||fd|| of InputGradient's gradient g at x against central differences fd of
// the engine's forward pass; also expects InputGradient's forward output to be the engine's.
double GradientError(const NetworkDef& def, const std::string& output, const Tensor& x,
                     uint64_t seed = 9) {
  Rng rng(seed);
  Network network(def);
  InputGradient gradient(def, output, x.dim(0));
  const Tensor y = gradient.Forward(x);
  const Tensor engine = network.Forward(x, {output})[0];
  EXPECT_EQ(ShapeToString(y.shape()), ShapeToString(engine.shape()));
  for (int64_t i = 0; i < y.size(); ++i) {
    EXPECT_NEAR(y.data()[i], engine.data()[i], 1e-4 * std::max(1.0f, std::fabs(engine.data()[i])))
        << output << " forward output " << i;
  }
  const Tensor w = RandomTensor(y.shape(), rng);
  const Tensor g = gradient.Backward(w);
  EXPECT_EQ(ShapeToString(g.shape()), ShapeToString(x.shape()));
  double error = 0, norm = 0;
  Tensor probe = x;
  for (int64_t i = 0; i < x.size(); ++i) {
    probe.data()[i] = x.data()[i] + kStep;
    const double up = Weighted(network, output, probe, w);
    probe.data()[i] = x.data()[i] - kStep;
    const double down = Weighted(network, output, probe, w);
    probe.data()[i] = x.data()[i];
    const double fd = (up - down) / (2.0 * static_cast<double>(kStep));
    error += (g.data()[i] - fd) * (g.data()[i] - fd);
    norm += fd * fd;
  }
  EXPECT_GT(norm, 0) << "the gradient of the test function is zero: the test proves nothing";
  return std::sqrt(error / norm);
}

double GradientError(const NetworkDef& def, const std::string& output, int64_t batch,
                     float lo = -1.0f, float hi = 1.0f) {
  Rng rng(4);
  Shape shape = def.input_shape;
  shape[0] = batch;
  return GradientError(def, output, RandomTensor(shape, rng, lo, hi));
}

TEST(InputGradientTransformer, MatMulWithWeightsBiasAndBroadcastBatches) {
  Rng rng(3);
  // Tokens times a weight matrix with a bias; a 4-D product whose right operand broadcasts over
  // dim 1 (its gradient is summed over it); a batched weight.
  const NetworkDef def =
      Def({1, 2, 3, 4},
          {MakeLayer("fc", LayerType::kMatMul, {"data"}, MatMulParams{true},
                     {RandomTensor({4, 5}, rng), RandomTensor({5}, rng)}),
           MakeLayer("head", LayerType::kSlice, {"data"}, SliceParams{{1}, {1}, {1}, {1}, false}),
           MakeLayer("head_t", LayerType::kTranspose, {"head"}, TransposeParams{{0, 1, 3, 2}}),
           MakeLayer("pairs", LayerType::kMatMul, {"data", "head_t"}, MatMulParams{}),
           MakeLayer("batched", LayerType::kMatMul, {"data"}, MatMulParams{},
                     {RandomTensor({2, 4, 3}, rng)})});
  for (const std::string out : {"fc", "pairs", "batched"}) {
    EXPECT_LE(GradientError(def, out, 2), kTolerance) << out;
  }
}

TEST(InputGradientTransformer, AttentionProductsOfTwoActivations) {
  // softmax(x x^T / 2) x: both products multiply two computed tensors, x read three times.
  const NetworkDef def = Def(
      {1, 5, 6}, {MakeLayer("xt", LayerType::kTranspose, {"data"}, TransposeParams{{0, 2, 1}}),
                  MakeLayer("scores", LayerType::kMatMul, {"data", "xt"}, MatMulParams{}),
                  MakeLayer("scaled", LayerType::kBinary, {"scores"}, BinaryParams{BinaryOp::kMul},
                            {Tensor({1}, {0.5f})}),
                  MakeLayer("attention", LayerType::kSoftmax, {"scaled"}, SoftmaxParams{-1, false}),
                  MakeLayer("mixed", LayerType::kMatMul, {"attention", "data"}, MatMulParams{})});
  EXPECT_LE(GradientError(def, "mixed", 2), kTolerance);
}

TEST(InputGradientTransformer, LayerNormAndSoftmaxOnAnyAxis) {
  Rng rng(5);
  const NetworkDef def =
      Def({1, 3, 4, 5},
          {MakeLayer("ln_last", LayerType::kLayerNorm, {"data"}, LayerNormParams{-1, 1e-5f},
                     {RandomTensor({5}, rng, 0.5f, 1.5f), RandomTensor({5}, rng)}),
           MakeLayer("ln_two", LayerType::kLayerNorm, {"data"}, LayerNormParams{2, 1e-5f},
                     {RandomTensor({20}, rng, 0.5f, 1.5f), RandomTensor({20}, rng)}),
           MakeLayer("softmax_mid", LayerType::kSoftmax, {"data"}, SoftmaxParams{1, false}),
           MakeLayer("softmax_flat", LayerType::kSoftmax, {"data"}, SoftmaxParams{2, true})});
  for (const std::string out : {"ln_last", "ln_two", "softmax_mid", "softmax_flat"}) {
    EXPECT_LE(GradientError(def, out, 2, -2.0f, 2.0f), kTolerance) << out;
  }
}

TEST(InputGradientTransformer, EveryUnaryFunction) {
  for (UnaryOp op : {UnaryOp::kGeluErf, UnaryOp::kGeluTanh, UnaryOp::kErf, UnaryOp::kSqrt,
                     UnaryOp::kExp, UnaryOp::kLog, UnaryOp::kAbs, UnaryOp::kNeg, UnaryOp::kSigmoid,
                     UnaryOp::kTanh, UnaryOp::kReciprocal}) {
    const NetworkDef def =
        Def({1, 4, 6}, {MakeLayer("f", LayerType::kUnary, {"data"}, UnaryParams{op})});
    // sqrt, log and 1/x on (0.5, 2); abs away from its kink at 0.
    const bool positive = op == UnaryOp::kSqrt || op == UnaryOp::kLog ||
                          op == UnaryOp::kReciprocal || op == UnaryOp::kAbs;
    EXPECT_LE(GradientError(def, "f", 2, positive ? 0.5f : -2.0f, 2.0f), kTolerance)
        << UnaryOpName(op);
  }
}

TEST(InputGradientTransformer, EveryBinaryOpBroadcastingValuesAndConstants) {
  Rng rng(6);
  for (BinaryOp op : {BinaryOp::kAdd, BinaryOp::kSub, BinaryOp::kMul, BinaryOp::kDiv,
                      BinaryOp::kPow, BinaryOp::kMax, BinaryOp::kMin}) {
    // x (N x 3 x 4) with its first column (N x 3 x 1, broadcast over the last dim), with a constant
    // (1 x 4) on either side; inputs in (0.5, 2.5) keep pow and division smooth, the separated
    // values keep max and min away from ties.
    const Tensor constant = RandomTensor({1, 4}, rng, 0.6f, 2.4f);
    const NetworkDef def =
        Def({1, 3, 4},
            {MakeLayer("row", LayerType::kSlice, {"data"}, SliceParams{{2}, {0}, {1}, {1}, false}),
             MakeLayer("values", LayerType::kBinary, {"data", "row"}, BinaryParams{op}),
             MakeLayer("swapped", LayerType::kBinary, {"row", "data"}, BinaryParams{op}),
             MakeLayer("right", LayerType::kBinary, {"data"}, BinaryParams{op, false}, {constant}),
             MakeLayer("left", LayerType::kBinary, {"data"}, BinaryParams{op, true}, {constant})});
    Rng input_rng(7);
    Tensor x = SeparatedInput({2, 3, 4}, input_rng, 1.0f);
    for (float& v : x.values()) v += 1.5f;
    for (const std::string out : {"values", "swapped", "right", "left"}) {
      EXPECT_LE(GradientError(def, out, x), kTolerance) << BinaryOpName(op) << " " << out;
    }
  }
}

TEST(InputGradientTransformer, TransposeReshapeSliceConcatAndConstants) {
  Rng rng(8);
  const NetworkDef def = Def(
      {1, 2, 3, 4},
      {MakeLayer("perm", LayerType::kTranspose, {"data"}, TransposeParams{{0, 3, 1, 2}}),
       MakeLayer("flat", LayerType::kReshape, {"perm"}, ReshapeParams{{0, 4, 6}}),
       MakeLayer("flatten", LayerType::kFlatten, {"data"}, FlattenParams{1}),
       // Every other token backwards, then one dropped row.
       MakeLayer("strided", LayerType::kSlice, {"flat"}, SliceParams{{2}, {5}, {-2}, {3}, false}),
       MakeLayer("row", LayerType::kSlice, {"flat"}, SliceParams{{1}, {2}, {1}, {1}, true}),
       MakeLayer("token", LayerType::kConstant, {}, {}, {RandomTensor({1, 4, 2}, rng)}),
       MakeLayer("cat", LayerType::kConcat, {"token", "flat", "flat"}, ConcatParams{-1}),
       MakeLayer("scaled", LayerType::kBinary, {"cat"}, BinaryParams{BinaryOp::kMul},
                 {RandomTensor({1, 1, 14}, rng)})});
  for (const std::string out : {"perm", "flatten", "strided", "row", "scaled"}) {
    EXPECT_LE(GradientError(def, out, 2), kTolerance) << out;
  }
}

TEST(InputGradientTransformer, EveryReduction) {
  for (ReduceOp op :
       {ReduceOp::kMean, ReduceOp::kSum, ReduceOp::kMax, ReduceOp::kL2, ReduceOp::kLogSumExp}) {
    const NetworkDef def =
        Def({1, 3, 4, 2},
            {MakeLayer("one", LayerType::kReduce, {"data"}, ReduceParams{op, {2}, true}),
             MakeLayer("two", LayerType::kReduce, {"data"}, ReduceParams{op, {1, 3}, false})});
    Rng rng(9);
    const Tensor x = SeparatedInput({2, 3, 4, 2}, rng, 2.0f);  // no ties of max
    for (const std::string out : {"one", "two"}) {
      EXPECT_LE(GradientError(def, out, x), kTolerance) << ReduceOpName(op) << " " << out;
    }
  }
}

TEST(InputGradientTransformer, InnerProductOnAMapAndOnTokens) {
  testing::NetBuilder net({1, 3, 4, 5});
  const std::string relu = net.ReLU("relu", "data", 0.3f);
  const std::string fc = net.InnerProduct("fc", relu, 6);
  const std::string fc2 = net.InnerProduct("fc2", "data", 4, false);
  Rng input_rng(13);
  EXPECT_LE(GradientError(net.def(), fc, SeparatedInput({2, 3, 4, 5}, input_rng)), kTolerance);
  EXPECT_LE(GradientError(net.def(), fc2, 3), kTolerance);

  Rng rng(10);
  const NetworkDef def =
      Def({1, 3, 4}, {MakeLayer("gelu", LayerType::kUnary, {"data"}, UnaryParams{UnaryOp::kTanh}),
                      MakeLayer("fc", LayerType::kInnerProduct, {"gelu"}, InnerProductParams{5},
                                {RandomTensor({5, 12}, rng), RandomTensor({5}, rng)})});
  EXPECT_LE(GradientError(def, "fc", 3), kTolerance);
}

// The whole tiny ViT (patch convolution in the plain layout, tokens, a constant prefix, two
// blocks, the class token) and the tiny ResNet (channels-last, residual Adds).
TEST(InputGradientTransformer, TinyVitAndResNetEndToEnd) {
  const NetworkDef vit = testing::TinyVit(3);
  for (const std::string out : {"block2", "cls"}) {
    EXPECT_LE(GradientError(vit, out, 1), kTolerance) << out;
  }
  Rng rng(11);
  EXPECT_LE(GradientError(testing::TinyResNet(3, 4, 8), "head", SeparatedInput({2, 3, 8, 8}, rng)),
            kTolerance);
}

TEST(InputGradientTransformer, ATokenInputAndPadding) {
  // The input itself a token tensor, as the calibration's tail from a block output; constant
  // padding of a map (GeM's).
  Rng rng(12);
  const NetworkDef tokens =
      Def({1, 4, 6}, {MakeLayer("ln", LayerType::kLayerNorm, {"data"}, LayerNormParams{-1, 1e-6f},
                                {RandomTensor({6}, rng, 0.5f, 1.5f), RandomTensor({6}, rng)})});
  EXPECT_LE(GradientError(tokens, "ln", 2), kTolerance);
  const NetworkDef map =
      Def({1, 2, 4, 5},
          {MakeLayer("pad", LayerType::kPad, {"data"}, PadParams{{0, 0, 1, 2, 0, 0, 0, 1}, 2.0f}),
           MakeLayer("scaled", LayerType::kBinary, {"pad"}, BinaryParams{BinaryOp::kMul},
                     {RandomTensor({1, 2, 5, 8}, rng)})});
  EXPECT_LE(GradientError(map, "scaled", 2), kTolerance);
}

}  // namespace
}  // namespace vprfilter
