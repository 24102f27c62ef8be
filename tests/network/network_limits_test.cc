// Limits before allocation (network): shape inference multiplies and adds file-provided numbers
// with overflow checks, refuses empty and absurd tensors naming the layer, and the non-finite
// weight scan reports every blob holding NaN or Inf.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/network/network_def.h"
#include "vprfilter/network/non_finite_weights.h"
#include "vprfilter/network/random_weights.h"

namespace vprfilter {
namespace {

using testing::ErrorMessageOf;

LayerDef Layer(const std::string& name, LayerType type, LayerParams params,
               std::vector<std::string> inputs = {"data"}) {
  LayerDef layer;
  layer.name = name;
  layer.source_type = LayerTypeName(type);
  layer.type = type;
  layer.params = std::move(params);
  layer.inputs = std::move(inputs);
  return layer;
}

ConvolutionParams Conv(int64_t out_channels, int64_t kernel = 3) {
  ConvolutionParams p;
  p.out_channels = out_channels;
  p.kernel_h = p.kernel_w = kernel;
  return p;
}

const Shape kImage = {1, 3, 32, 32};

std::string OutputError(const LayerDef& layer, const std::vector<Shape>& in = {kImage}) {
  return ErrorMessageOf([&] { InferOutputShape(layer, in); });
}

TEST(ModelFormat, NamesRoundTripAndOthersAreRefused) {
  for (const ModelFormat f : {ModelFormat::kCaffe, ModelFormat::kOnnx}) {
    EXPECT_EQ(ModelFormatFromString(ModelFormatName(f), "format"), f);
  }
  EXPECT_EQ(ErrorMessageOf([] { ModelFormatFromString("tflite", "\"format\""); }),
            "\"format\" must be \"caffe\" or \"onnx\", got \"tflite\"");
}

TEST(ShapeLimits, ConvolutionWithAbsurdChannelsOrGeometry) {
  EXPECT_EQ(OutputError(Layer("c", LayerType::kConvolution, Conv(1000000000000))),
            "layer 'c' (Convolution) weights: shape 1000000000000x3x3x3 has 27000000000000 "
            "elements, more than the limit of 17179869184");
  EXPECT_EQ(OutputError(Layer("c", LayerType::kConvolution, Conv(0))),
            "layer 'c' (Convolution): needs a positive number of output channels, got 0");
  EXPECT_EQ(OutputError(Layer("c", LayerType::kConvolution, Conv(4, 0))),
            "layer 'c' (Convolution): kernel 0, stride 1 and dilation 1 must be positive");
  ConvolutionParams dilated = Conv(4);
  dilated.dilation_h = std::numeric_limits<int64_t>::max() / 2 + 1;
  EXPECT_EQ(OutputError(Layer("c", LayerType::kConvolution, dilated)),
            "layer 'c' (Convolution): 4611686018427387904 * 2 overflows int64");
  ConvolutionParams padded = Conv(4);
  padded.pad_top = padded.pad_bottom = std::numeric_limits<int64_t>::max() / 2 + 1;
  EXPECT_EQ(OutputError(Layer("c", LayerType::kConvolution, padded)),
            "layer 'c' (Convolution): 4611686018427387904 + 4611686018427387904 overflows int64");
  ConvolutionParams negative = Conv(4);
  negative.pad_left = -2;
  EXPECT_EQ(OutputError(Layer("c", LayerType::kConvolution, negative)),
            "layer 'c' (Convolution): padding -2+0 must not be negative");
  // Many channels and a large map: the output, not the weights, is too large.
  EXPECT_EQ(OutputError(Layer("c", LayerType::kConvolution, Conv(100000, 1)), {{1, 1, 1000, 1000}}),
            "layer 'c' (Convolution) output: shape 1x100000x1000x1000 has 100000000000 elements, "
            "more than the limit of 17179869184");
}

TEST(ShapeLimits, ReshapePadConcatAndInnerProduct) {
  EXPECT_EQ(OutputError(
                Layer("r", LayerType::kReshape, ReshapeParams{{1, 1000000000000, 1000000000000}})),
            "layer 'r' (Reshape): 1000000000000 * 1000000000000 overflows int64");
  EXPECT_EQ(OutputError(Layer("r", LayerType::kReshape, ReshapeParams{{1, -5, 3}})),
            "layer 'r' (Reshape): negative dimension in the target shape");
  const int64_t p = 1000000000000000;  // 1e15
  EXPECT_EQ(OutputError(Layer("p", LayerType::kPad, PadParams{{0, 0, p, p, 0, 0, p, p}})),
            "layer 'p' (Pad) output: shape 1x3x2000000000000032x2000000000000032 has more "
            "elements than int64 can count");
  EXPECT_EQ(OutputError(Layer("p", LayerType::kPad,
                              PadParams{{0, 0, 100000, 100000, 0, 0, 100000, 100000}})),
            "layer 'p' (Pad) output: shape 1x3x200032x200032 has 120038403072 elements, more than "
            "the limit of "
            "17179869184");
  const int64_t big = std::numeric_limits<int64_t>::max() / 2 + 1;
  EXPECT_EQ(OutputError(Layer("cat", LayerType::kConcat, ConcatParams{1}, {"a", "b"}),
                        {{1, big}, {1, big}}),
            "layer 'cat' (Concat): 4611686018427387904 + 4611686018427387904 overflows int64");
  EXPECT_EQ(
      OutputError(Layer("fc", LayerType::kInnerProduct, InnerProductParams{1000000000, true})),
      "layer 'fc' (InnerProduct) weights: shape 1000000000x3072 has 3072000000000 "
      "elements, more than the limit of 17179869184");
}

TEST(ShapeLimits, EmptyOutputsAreRefused) {
  EXPECT_EQ(OutputError(Layer("r", LayerType::kReLU, ReLUParams{}), {{1, 0, 4, 4}}),
            "layer 'r' (ReLU): output shape 1x0x4x4 has a dimension that is not positive");
}

NetworkDef TwoConvs() {
  NetworkDef def;
  def.name = "two";
  def.input_shape = {1, 3, 16, 16};
  def.layers.push_back(Layer("c1", LayerType::kConvolution, Conv(4)));
  def.layers.push_back(Layer("c2", LayerType::kConvolution, Conv(5), {"c1"}));
  return def;
}

TEST(ShapeLimits, InferShapesRefusesBadInputsDuplicatesAndTooManyLayers) {
  NetworkDef def = TwoConvs();
  EXPECT_EQ(InferShapes(def, def.input_shape).back(), (Shape{1, 5, 12, 12}));
  EXPECT_EQ(ErrorMessageOf([&] {
              InferShapes(def, {1, 0, 16, 16});
            }),
            "network input 'data' has shape 1x0x16x16; every dimension must be positive");
  EXPECT_EQ(ErrorMessageOf([&] {
              InferShapes(def, {1, 3, 1 << 20, 1 << 20});
            }),
            "network input 'data': shape 1x3x1048576x1048576 has 3298534883328 elements, more "
            "than the limit of 17179869184");
  def.layers[1].name = "c1";
  EXPECT_EQ(ErrorMessageOf([&] { InferShapes(def, def.input_shape); }),
            "layer 'c1' (Convolution): duplicate name (an earlier layer or the network input has "
            "it)");
  def.layers[1].name = "data";
  EXPECT_EQ(ErrorMessageOf([&] { InferShapes(def, def.input_shape); }),
            "layer 'data' (Convolution): duplicate name (an earlier layer or the network input "
            "has it)");
  NetworkDef many;
  many.name = "many";
  many.input_shape = {1, 3, 4, 4};
  many.layers.assign(kMaxLayers + 1, Layer("r", LayerType::kReLU, ReLUParams{}));
  EXPECT_EQ(ErrorMessageOf([&] { InferShapes(many, many.input_shape); }),
            "network 'many' has 100001 layers, more than the limit of 100000");
}

TEST(NonFiniteWeights, ReportsEveryBlobWithNaNOrInf) {
  NetworkDef def = TwoConvs();
  FillRandomWeights(def, 3);
  EXPECT_TRUE(FindNonFiniteWeights(def).empty());
  def.layers[0].blobs[0].values()[5] = std::nanf("");
  def.layers[0].blobs[0].values()[6] = std::nanf("");
  def.layers[0].blobs[0].values()[7] = -INFINITY;
  def.layers[1].blobs[1].values()[0] = INFINITY;
  const auto found = FindNonFiniteWeights(def);
  ASSERT_EQ(found.size(), 2u);
  EXPECT_EQ(found[0].layer, "c1");
  EXPECT_EQ(found[0].blob, 0);
  EXPECT_EQ(found[0].role, "weights");
  EXPECT_EQ(found[0].nan_count, 2);
  EXPECT_EQ(found[0].inf_count, 1);
  EXPECT_EQ(found[0].size, 108);
  EXPECT_EQ(DescribeNonFiniteBlob(found[0]),
            "layer 'c1' (Convolution) blob 0 (weights): 2 NaN and 1 infinite of 108 values");
  EXPECT_EQ(DescribeNonFiniteBlob(found[1]),
            "layer 'c2' (Convolution) blob 1 (bias): 0 NaN and 1 infinite of 5 values");
  // Only the first layers: what a network computed up to c1 reads.
  EXPECT_EQ(FindNonFiniteWeights(def, 1).size(), 1u);
  EXPECT_TRUE(FindNonFiniteWeights(def, 0).empty());
}

}  // namespace
}  // namespace vprfilter
