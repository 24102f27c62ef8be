#include "vprfilter/importers/onnx_importer.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <onnx/onnx_pb.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <numeric>
#include <regex>
#include <sstream>

#include <opencv2/dnn.hpp>

#include "importers/onnx_model_builder.h"
#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/network/network.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;
using ::testing::FloatNear;
using ::testing::HasSubstr;
using ::testing::Pointwise;

std::string ErrorOf(const std::string& path) {
  try {
    ImportOnnx(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(OnnxImporterTest, ConvWithAsymmetricPads) {
  ModelBuilder b(10);
  b.Floats("w", {4, 3, 3, 3}, Iota(108));
  b.Floats("bias", {4}, {0.5f, 1.5f, 2.5f, 3.5f});
  auto& conv = b.Node("Conv", {"data", "w", "bias"}, {"conv1"});
  SetInts(conv, "pads", {0, 1, 2, 3});  // ONNX: h_begin, w_begin, h_end, w_end
  SetInts(conv, "strides", {2, 1});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  EXPECT_EQ(def.source_format, ModelFormat::kOnnx);
  EXPECT_EQ(def.source_files, std::vector<std::string>{(dir / "model.onnx").string()});
  EXPECT_EQ(def.input_name, "data");
  EXPECT_EQ(def.input_shape, (Shape{1, 3, 8, 8}));
  ASSERT_EQ(def.layers.size(), 1u);
  const LayerDef& layer = def.layers[0];
  EXPECT_EQ(layer.name, "conv1");
  EXPECT_EQ(layer.source_type, "Conv");
  EXPECT_EQ(layer.type, LayerType::kConvolution);
  EXPECT_EQ(layer.inputs, std::vector<std::string>{"data"});
  const auto& p = std::get<ConvolutionParams>(layer.params);
  EXPECT_EQ(p.out_channels, 4);
  EXPECT_EQ(p.kernel_h, 3);  // from the weights: no kernel_shape attribute
  EXPECT_EQ(p.kernel_w, 3);
  EXPECT_EQ(p.stride_h, 2);
  EXPECT_EQ(p.stride_w, 1);
  EXPECT_EQ(p.pad_top, 0);
  EXPECT_EQ(p.pad_left, 1);
  EXPECT_EQ(p.pad_bottom, 2);
  EXPECT_EQ(p.pad_right, 3);
  EXPECT_EQ(p.groups, 1);
  EXPECT_TRUE(p.has_bias);
  ASSERT_EQ(layer.blobs.size(), 2u);
  EXPECT_EQ(layer.blobs[0].shape(), (Shape{4, 3, 3, 3}));
  EXPECT_EQ(layer.blobs[0].values(), Iota(108));
  EXPECT_THAT(layer.blobs[1].values(), ElementsAre(0.5f, 1.5f, 2.5f, 3.5f));
  // (8 + 0 + 2 - 3) / 2 + 1 = 4 rows, (8 + 1 + 3 - 3) / 1 + 1 = 10 columns.
  EXPECT_EQ(InferShapes(def, def.input_shape).back(), (Shape{1, 4, 4, 10}));
}

TEST(OnnxImporterTest, ConvAutoPadSame) {
  for (const std::string mode : {"SAME_UPPER", "SAME_LOWER"}) {
    ModelBuilder b(13);
    b.Floats("w", {6, 1, 3, 3}, Iota(54));
    auto& conv = b.Node("Conv", {"data", "w"}, {"dw"});
    SetString(conv, "auto_pad", mode);
    SetInts(conv, "kernel_shape", {3, 3});
    SetInts(conv, "strides", {2, 2});
    SetInt(conv, "group", 3);
    testing::TempDir dir;
    const NetworkDef def = ImportOnnx(b.Save(dir));
    ASSERT_EQ(def.layers.size(), 1u);
    const auto& p = std::get<ConvolutionParams>(def.layers[0].params);
    // Output ceil(8 / 2) = 4 needs (4 - 1) * 2 + 3 - 8 = 1 pixel of padding per axis.
    const int64_t begin = mode == "SAME_UPPER" ? 0 : 1;
    EXPECT_EQ(p.pad_top, begin) << mode;
    EXPECT_EQ(p.pad_left, begin) << mode;
    EXPECT_EQ(p.pad_bottom, 1 - begin) << mode;
    EXPECT_EQ(p.pad_right, 1 - begin) << mode;
    EXPECT_EQ(p.groups, 3);
    EXPECT_FALSE(p.has_bias);
    EXPECT_EQ(def.layers[0].blobs.size(), 1u);
    EXPECT_EQ(InferShapes(def, def.input_shape).back(), (Shape{1, 6, 4, 4}));
  }
}

TEST(OnnxImporterTest, ConvWeightsMustMatchInputChannels) {
  ModelBuilder b(13);
  b.Floats("w", {4, 2, 1, 1}, Iota(8));
  b.Node("Conv", {"data", "w"}, {"c"}, "bad_conv");
  testing::TempDir dir;
  EXPECT_THAT(ErrorOf(b.Save(dir)), HasSubstr("node 'bad_conv' (op 'Conv')"));
}

// Gemm with B as (O, I) (transB = 1) and as (I, O) (transB = 0, transposed at load); alpha and
// beta are folded into the blobs.
TEST(OnnxImporterTest, GemmTransBBothWays) {
  const std::vector<float> w_oi = Iota(5 * 12);  // (5 outputs, 12 inputs)
  std::vector<float> w_io(w_oi.size());
  for (int o = 0; o < 5; ++o) {
    for (int i = 0; i < 12; ++i) w_io[i * 5 + o] = w_oi[o * 12 + i];
  }
  for (int trans_b : {1, 0}) {
    ModelBuilder b(11, {1, 3, 2, 2});
    b.Node("Flatten", {"data"}, {"flat"});
    b.Floats("B", trans_b ? Shape{5, 12} : Shape{12, 5}, trans_b ? w_oi : w_io);
    b.Floats("C", {5}, {1, 2, 3, 4, 5});
    auto& gemm = b.Node("Gemm", {"flat", "B", "C"}, {"fc"});
    SetInt(gemm, "transB", trans_b);
    SetFloat(gemm, "alpha", 2.0f);
    SetFloat(gemm, "beta", 0.5f);
    testing::TempDir dir;
    const NetworkDef def = ImportOnnx(b.Save(dir));
    ASSERT_EQ(def.layers.size(), 2u);
    EXPECT_EQ(def.layers[0].type, LayerType::kFlatten);
    const LayerDef& fc = def.layers[1];
    EXPECT_EQ(fc.type, LayerType::kInnerProduct);
    EXPECT_EQ(fc.inputs, std::vector<std::string>{"flat"});
    ASSERT_EQ(fc.blobs.size(), 2u);
    EXPECT_EQ(fc.blobs[0].shape(), (Shape{5, 12}));
    std::vector<float> expected(w_oi.size());
    for (size_t i = 0; i < w_oi.size(); ++i) expected[i] = 2.0f * w_oi[i];
    EXPECT_EQ(fc.blobs[0].values(), expected) << "transB " << trans_b;
    EXPECT_THAT(fc.blobs[1].values(), ElementsAre(0.5f, 1.0f, 1.5f, 2.0f, 2.5f));
    EXPECT_EQ(InferShapes(def, def.input_shape).back(), (Shape{1, 5}));
  }
}

TEST(OnnxImporterTest, GemmTransAIsRejected) {
  ModelBuilder b(11, {1, 3, 1, 1});
  b.Node("Flatten", {"data"}, {"flat"});
  b.Floats("B", {3, 3}, Iota(9));
  SetInt(b.Node("Gemm", {"flat", "B"}, {"fc"}, "fc_node"), "transA", 1);
  testing::TempDir dir;
  const std::string error = ErrorOf(b.Save(dir));
  EXPECT_THAT(error, HasSubstr("node 'fc_node' (op 'Gemm')"));
  EXPECT_THAT(error, HasSubstr("transA"));
}

// MatMul with a constant right-hand side plus the Add of a bias vector become one inner product,
// named after the Add's output.
TEST(OnnxImporterTest, MatMulAndBiasAddFoldIntoOneInnerProduct) {
  ModelBuilder b(13, {1, 2, 1, 1});
  b.Node("Flatten", {"data"}, {"flat"});
  b.Floats("W", {2, 3}, {1, 2, 3, 4, 5, 6});  // (inputs, outputs)
  b.Node("MatMul", {"flat", "W"}, {"mm"});
  b.Floats("bias", {3}, {10, 20, 30});
  b.Node("Add", {"mm", "bias"}, {"logits"});
  b.Node("Relu", {"logits"}, {"out"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 3u);
  const LayerDef& fc = def.layers[1];
  EXPECT_EQ(fc.name, "logits");
  EXPECT_EQ(fc.type, LayerType::kInnerProduct);
  EXPECT_EQ(fc.blobs[0].shape(), (Shape{3, 2}));
  EXPECT_THAT(fc.blobs[0].values(), ElementsAre(1, 4, 2, 5, 3, 6));
  ASSERT_EQ(fc.blobs.size(), 2u);
  EXPECT_THAT(fc.blobs[1].values(), ElementsAre(10, 20, 30));
  EXPECT_EQ(def.layers[2].inputs, std::vector<std::string>{"logits"});
  EXPECT_EQ(InferShapes(def, def.input_shape).back(), (Shape{1, 3}));
}

// With a second reader of the MatMul output, folding the bias would change what that reader sees.
TEST(OnnxImporterTest, BiasAddStaysSeparateWhenTheInnerProductHasOtherReaders) {
  ModelBuilder b(13, {1, 2, 1, 1});
  b.Node("Flatten", {"data"}, {"flat"});
  b.Floats("W", {2, 3}, Iota(6));
  b.Node("MatMul", {"flat", "W"}, {"mm"});
  b.Floats("bias", {1, 3}, {10, 20, 30});
  b.Node("Add", {"mm", "bias"}, {"logits"});
  b.Node("Add", {"logits", "mm"}, {"both"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 4u);
  EXPECT_EQ(def.layers[1].name, "mm");
  EXPECT_EQ(def.layers[1].blobs.size(), 1u);
  EXPECT_EQ(def.layers[2].type, LayerType::kChannelAffine);
  EXPECT_THAT(def.layers[2].blobs.at(1).values(), ElementsAre(10, 20, 30));
  EXPECT_EQ(def.layers[3].inputs, (std::vector<std::string>{"logits", "mm"}));
}

TEST(OnnxImporterTest, ClipBoundsFromAttributesBeforeOpset11) {
  ModelBuilder b(10);
  auto& clip = b.Node("Clip", {"data"}, {"relu6"});
  SetFloat(clip, "min", 0.0f);
  SetFloat(clip, "max", 6.0f);
  b.Node("Clip", {"relu6"}, {"unbounded"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 2u);
  EXPECT_EQ(def.layers[0].type, LayerType::kClip);
  EXPECT_EQ(std::get<ClipParams>(def.layers[0].params).min, 0.0f);
  EXPECT_EQ(std::get<ClipParams>(def.layers[0].params).max, 6.0f);
  EXPECT_EQ(std::get<ClipParams>(def.layers[1].params).min, std::numeric_limits<float>::lowest());
  EXPECT_EQ(std::get<ClipParams>(def.layers[1].params).max, std::numeric_limits<float>::max());
}

TEST(OnnxImporterTest, ClipBoundsFromInputsFromOpset11) {
  ModelBuilder b(11);
  b.Floats("lo", {}, {-1.0f});
  b.Floats("hi", {}, {6.0f});
  b.Node("Clip", {"data", "lo", "hi"}, {"both"});
  b.Node("Clip", {"both", "", "hi"}, {"max_only"});
  b.Node("Clip", {"max_only", "lo"}, {"min_only"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 3u);
  const auto clip = [&](int i) { return std::get<ClipParams>(def.layers[i].params); };
  EXPECT_EQ(clip(0).min, -1.0f);
  EXPECT_EQ(clip(0).max, 6.0f);
  EXPECT_EQ(clip(1).min, std::numeric_limits<float>::lowest());
  EXPECT_EQ(clip(1).max, 6.0f);
  EXPECT_EQ(clip(2).min, -1.0f);
  EXPECT_EQ(clip(2).max, std::numeric_limits<float>::max());
}

TEST(OnnxImporterTest, ClipBoundsMustBeKnownAtLoadTime) {
  ModelBuilder b(11);
  b.Node("Clip", {"data", "data"}, {"c"}, "clip_node");
  testing::TempDir dir;
  EXPECT_THAT(ErrorOf(b.Save(dir)), HasSubstr("node 'clip_node' (op 'Clip')"));
}

// The PyTorch `x.view(x.size(0), -1)` pattern: the shape subgraph is evaluated at load time and
// only the Reshape remains.
TEST(OnnxImporterTest, ShapeSubgraphFoldsIntoOneReshape) {
  for (int64_t opset : {11, 13}) {
    ModelBuilder b(opset, {1, 3, 4, 4});
    b.Node("Relu", {"data"}, {"x"});
    b.Node("Shape", {"x"}, {"shape"});
    auto& index = b.Node("Constant", {}, {"zero"});
    auto* value = index.add_attribute();
    value->set_name("value");
    value->set_type(onnx::AttributeProto::TENSOR);
    value->mutable_t()->set_data_type(onnx::TensorProto::INT64);
    value->mutable_t()->add_int64_data(0);  // a scalar index
    b.Node("Gather", {"shape", "zero"}, {"batch"});
    if (opset >= 13) {
      b.Ints("axes", {1}, {0});
      b.Node("Unsqueeze", {"batch", "axes"}, {"batch1"});
    } else {
      SetInts(b.Node("Unsqueeze", {"batch"}, {"batch1"}), "axes", {0});
    }
    b.Ints("minus_one", {1}, {-1});
    SetInt(b.Node("Concat", {"batch1", "minus_one"}, {"target"}), "axis", 0);
    b.Node("Reshape", {"x", "target"}, {"flat"});
    testing::TempDir dir;
    const NetworkDef def = ImportOnnx(b.Save(dir));
    ASSERT_EQ(def.layers.size(), 2u) << "opset " << opset;
    const LayerDef& reshape = def.layers[1];
    EXPECT_EQ(reshape.name, "flat");
    EXPECT_EQ(reshape.type, LayerType::kReshape);
    EXPECT_EQ(reshape.inputs, std::vector<std::string>{"x"});
    EXPECT_EQ(std::get<ReshapeParams>(reshape.params).shape, (Shape{1, -1}));
    EXPECT_EQ(InferShapes(def, def.input_shape).back(), (Shape{1, 48}));
  }
}

TEST(OnnxImporterTest, FoldsSliceCastArithmeticAndConstantOfShape) {
  ModelBuilder b(13, {1, 4, 2, 3});
  b.Ints("i0", {1}, {0});
  b.Ints("i1", {1}, {1});
  b.Ints("i2", {1}, {2});
  b.Ints("end", {1}, {std::numeric_limits<int64_t>::max()});
  b.Node("Shape", {"data"}, {"s"});             // [1, 4, 2, 3]
  b.Node("Slice", {"s", "i2", "end"}, {"hw"});  // [2, 3]
  SetInt(b.Node("Cast", {"hw"}, {"hw_f"}), "to", onnx::TensorProto::FLOAT);
  b.Floats("two", {}, {2.0f});
  b.Node("Mul", {"hw_f", "two"}, {"hw2_f"});  // [4., 6.]
  SetInt(b.Node("Cast", {"hw2_f"}, {"hw2"}), "to", onnx::TensorProto::INT64);
  b.Node("Slice", {"hw2", "i1", "i2"}, {"w"});    // [6]
  b.Node("Gather", {"s", "i1"}, {"c"});           // [4]
  b.Node("Div", {"c", "i2"}, {"c_half"});         // [2]
  b.Node("Slice", {"s", "i0", "i1"}, {"batch"});  // [1]
  b.Node("ConstantOfShape", {"i1"}, {"zero_f"});  // [0.]
  SetInt(b.Node("Cast", {"zero_f"}, {"zero"}), "to", onnx::TensorProto::INT64);
  b.Node("Gather", {"hw", "i0"}, {"h"});   // [2]
  b.Node("Sub", {"h", "zero"}, {"rows"});  // [2]
  SetInt(b.Node("Concat", {"batch", "c_half", "rows", "w"}, {"target"}), "axis", 0);
  b.Node("Reshape", {"data", "target"}, {"r"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 1u);
  EXPECT_EQ(std::get<ReshapeParams>(def.layers[0].params).shape, (Shape{1, 2, 2, 6}));
  EXPECT_EQ(InferShapes(def, def.input_shape).back(), (Shape{1, 2, 2, 6}));
}

TEST(OnnxImporterTest, FoldsTransposedWeightsOfAMatMul) {
  ModelBuilder b(13, {1, 3, 1, 1});
  b.Node("Flatten", {"data"}, {"flat"});
  b.Floats("w_oi", {2, 3}, {1, 2, 3, 4, 5, 6});
  b.Node("Transpose", {"w_oi"}, {"w_io"});
  b.Node("MatMul", {"flat", "w_io"}, {"fc"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 2u);
  EXPECT_THAT(def.layers[1].blobs.at(0).values(), ElementsAre(1, 2, 3, 4, 5, 6));
  EXPECT_EQ(def.layers[1].blobs.size(), 1u);
}

TEST(OnnxImporterTest, BatchNormalizationBecomesChannelAffine) {
  ModelBuilder b(9, {1, 2, 3, 3});
  b.Floats("scale", {2}, {2.0f, 0.5f});
  b.Floats("B", {2}, {1.0f, -1.0f});
  b.Floats("mean", {2}, {3.0f, -2.0f});
  b.Floats("var", {2}, {4.0f - 1e-3f, 16.0f - 1e-3f});
  SetFloat(b.Node("BatchNormalization", {"data", "scale", "B", "mean", "var"}, {"bn"}), "epsilon",
           1e-3f);
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 1u);
  const LayerDef& bn = def.layers[0];
  EXPECT_EQ(bn.type, LayerType::kChannelAffine);
  EXPECT_EQ(bn.source_type, "BatchNormalization");
  ASSERT_EQ(bn.blobs.size(), 2u);
  // scale = s / sqrt(var + eps) = {2 / 2, 0.5 / 4}; shift = B - mean * scale.
  EXPECT_THAT(bn.blobs[0].values(), Pointwise(FloatNear(1e-6f), {1.0f, 0.125f}));
  EXPECT_THAT(bn.blobs[1].values(), Pointwise(FloatNear(1e-6f), {-2.0f, -0.75f}));
}

TEST(OnnxImporterTest, ElementwiseOps) {
  ModelBuilder b(13, {1, 2, 2, 2});
  b.Floats("c11", {2, 1, 1}, {1.0f, 2.0f});
  b.Floats("c4", {1, 2, 1, 1}, {4.0f, 8.0f});
  b.Floats("scalar", {}, {3.0f});
  b.Node("Add", {"data", "c11"}, {"add"});
  b.Node("Mul", {"c4", "add"}, {"mul"});
  b.Node("Sub", {"scalar", "mul"}, {"sub"});
  b.Node("Div", {"sub", "c4"}, {"div"});
  b.Node("Add", {"div", "mul"}, {"sum2"});
  b.Node("Sum", {"sum2", "add", "div"}, {"sum3"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 6u);
  auto blob = [&](int layer, int i) { return def.layers[layer].blobs.at(i).values(); };
  for (int i = 0; i < 4; ++i) EXPECT_EQ(def.layers[i].type, LayerType::kChannelAffine) << i;
  EXPECT_THAT(blob(0, 0), ElementsAre(1, 1));
  EXPECT_THAT(blob(0, 1), ElementsAre(1, 2));
  EXPECT_THAT(blob(1, 0), ElementsAre(4, 8));
  EXPECT_THAT(blob(1, 1), ElementsAre(0, 0));
  EXPECT_THAT(blob(2, 0), ElementsAre(-1, -1));  // 3 - x
  EXPECT_THAT(blob(2, 1), ElementsAre(3, 3));
  EXPECT_THAT(blob(3, 0), ElementsAre(0.25f, 0.125f));
  EXPECT_EQ(def.layers[4].type, LayerType::kAdd);
  EXPECT_EQ(def.layers[4].inputs, (std::vector<std::string>{"div", "mul"}));
  EXPECT_EQ(def.layers[5].type, LayerType::kAdd);
  EXPECT_EQ(def.layers[5].inputs.size(), 3u);
}

TEST(OnnxImporterTest, ConstantsThatAreNotPerChannelBroadcast) {
  // (2) broadcasts along W, not C: a broadcast binary op, not a per-channel affine. So does a
  // constant divided by the tensor.
  ModelBuilder b(13, {1, 2, 2, 2});
  b.Floats("c", {2}, {1.0f, 2.0f});
  b.Floats("one", {}, {1.0f});
  b.Node("Add", {"data", "c"}, {"add"}, "add_node");
  b.Node("Div", {"one", "add"}, {"inverse"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 2u);
  EXPECT_EQ(def.layers[0].type, LayerType::kBinary);
  EXPECT_EQ(def.layers[0].blobs.at(0).shape(), (Shape{2}));
  const auto& inverse = std::get<BinaryParams>(def.layers[1].params);
  EXPECT_EQ(inverse.op, BinaryOp::kDiv);
  EXPECT_TRUE(inverse.constant_first);
  Network net(def);
  Tensor x({1, 2, 2, 2}, std::vector<float>{0, 1, 2, 3, 4, 5, 6, 7});
  const Tensor y = net.Forward(x, {"inverse"})[0];
  for (int i = 0; i < 8; ++i) EXPECT_FLOAT_EQ(y.data()[i], 1.0f / (i + (i % 2 == 0 ? 1 : 2)));
}

// cls_token.expand(B, -1, -1) as torch exports it (Equal, Where and Expand on the folded shape),
// then concatenated with the computed tokens.
TEST(OnnxImporterTest, AClassTokenIsFoldedAndConcatenated) {
  ModelBuilder b(17, {1, 4, 3});
  b.Floats("cls", {1, 1, 3}, {7.0f, 8.0f, 9.0f});
  auto ints = [&](const std::string& name, const std::vector<int64_t>& values) {
    auto* t = b.graph()->add_initializer();
    t->set_name(name);
    t->set_data_type(onnx::TensorProto::INT64);
    t->add_dims(static_cast<int64_t>(values.size()));
    for (int64_t v : values) t->add_int64_data(v);
  };
  ints("target", {1, -1, -1});
  ints("minus_one", {-1});
  ints("ones", {1, 1, 1});
  b.Node("Equal", {"target", "minus_one"}, {"is_free"});
  b.Node("Where", {"is_free", "ones", "target"}, {"expand_shape"});
  b.Node("Expand", {"cls", "expand_shape"}, {"cls_expanded"});
  auto& concat = b.Node("Concat", {"cls_expanded", "data"}, {"tokens"});
  SetInt(concat, "axis", 1);
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 2u);
  EXPECT_EQ(def.layers[0].type, LayerType::kConstant);
  EXPECT_EQ(def.layers[0].blobs.at(0).shape(), (Shape{1, 1, 3}));
  Network net(def);
  const Tensor out = net.Forward(Tensor({2, 4, 3}, 1.0f), {"tokens"})[0];
  ASSERT_EQ(out.shape(), (Shape{2, 5, 3}));
  EXPECT_EQ(out.data()[15], 7.0f);  // the second image's token
  EXPECT_EQ(out.data()[17], 9.0f);
  EXPECT_EQ(out.data()[18], 1.0f);
}

// A transformer block's ops: LayerNormalization (opset 17), MatMul of tokens with constant
// weights and its bias folded in, attention's product of two computed tensors after a
// Transpose, Softmax, and an Erf GELU.
TEST(OnnxImporterTest, TransformerOpsAtOpset17) {
  ModelBuilder b(17, {1, 4, 3});
  b.Floats("ln_scale", {3}, {1.0f, 2.0f, 0.5f});
  b.Floats("ln_bias", {3}, {0.0f, 0.1f, -0.1f});
  b.Floats("w", {3, 3}, Iota(9));
  b.Floats("bias", {3}, {0.5f, -0.5f, 0.25f});
  b.Floats("half", {}, {0.5f});
  auto& ln = b.Node("LayerNormalization", {"data", "ln_scale", "ln_bias"}, {"ln"});
  SetFloat(ln, "epsilon", 1e-6f);
  b.Node("MatMul", {"ln", "w"}, {"proj"});
  b.Node("Add", {"proj", "bias"}, {"proj_bias"});
  auto& t = b.Node("Transpose", {"proj_bias"}, {"keys"});
  SetInts(t, "perm", {0, 2, 1});
  b.Node("MatMul", {"proj_bias", "keys"}, {"scores"});
  auto& softmax = b.Node("Softmax", {"scores"}, {"attention"});
  SetInt(softmax, "axis", -1);
  b.Node("Erf", {"attention"}, {"erf"});
  b.Node("Mul", {"erf", "half"}, {"out"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  std::vector<LayerType> types;
  for (const LayerDef& layer : def.layers) types.push_back(layer.type);
  EXPECT_EQ(types, (std::vector<LayerType>{LayerType::kLayerNorm, LayerType::kMatMul,
                                           LayerType::kTranspose, LayerType::kMatMul,
                                           LayerType::kSoftmax, LayerType::kUnary,
                                           LayerType::kChannelAffine}));  // a scalar: per channel
  EXPECT_EQ(def.layers[1].name, "proj_bias");  // the bias folded into the product
  EXPECT_TRUE(std::get<MatMulParams>(def.layers[1].params).has_bias);
  EXPECT_FLOAT_EQ(std::get<LayerNormParams>(def.layers[0].params).epsilon, 1e-6f);
  Network net(def);
  const Tensor out = net.Forward(Tensor({2, 4, 3}, 0.5f), {"out"})[0];
  EXPECT_EQ(out.shape(), (Shape{2, 4, 4}));
  // Equal tokens: equal scores, so attention is 1/4 everywhere and out = erf(1/4) / 2.
  for (float v : out.values()) EXPECT_NEAR(v, std::erf(0.25f) / 2, 1e-6f);
}

TEST(OnnxImporterTest, PoolingAttributes) {
  ModelBuilder b(10, {1, 2, 7, 7});
  auto& max = b.Node("MaxPool", {"data"}, {"max"});
  SetInts(max, "kernel_shape", {3, 3});
  SetInts(max, "strides", {2, 2});
  SetInt(max, "ceil_mode", 1);
  auto& avg = b.Node("AveragePool", {"max"}, {"avg"});
  SetInts(avg, "kernel_shape", {2, 2});
  SetInts(avg, "pads", {1, 0, 0, 1});
  SetInt(avg, "count_include_pad", 1);
  b.Node("GlobalMaxPool", {"avg"}, {"gmax"});
  b.Node("GlobalAveragePool", {"gmax"}, {"gavg"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 4u);
  const auto pool = [&](int i) { return std::get<PoolingParams>(def.layers[i].params); };
  EXPECT_EQ(pool(0).method, PoolMethod::kMax);
  EXPECT_TRUE(pool(0).ceil_mode);
  EXPECT_EQ(pool(0).kernel_h, 3);
  EXPECT_EQ(pool(0).stride_w, 2);
  EXPECT_EQ(pool(1).method, PoolMethod::kAverage);
  EXPECT_EQ(pool(1).divisor, PoolingParams::AverageDivisor::kCaffe);
  EXPECT_EQ(pool(1).pad_top, 1);
  EXPECT_EQ(pool(1).pad_right, 1);
  EXPECT_FALSE(pool(1).ceil_mode);
  EXPECT_TRUE(pool(2).global);
  EXPECT_EQ(pool(2).method, PoolMethod::kMax);
  EXPECT_TRUE(pool(3).global);
  EXPECT_EQ(pool(3).method, PoolMethod::kAverage);
  const auto shapes = InferShapes(def, def.input_shape);
  EXPECT_EQ(shapes[1], (Shape{1, 2, 3, 3}));
  EXPECT_EQ(shapes[2], (Shape{1, 2, 3, 3}));
  EXPECT_EQ(shapes[4], (Shape{1, 2, 1, 1}));
}

TEST(OnnxImporterTest, PoolingDilationsAndStorageOrderAreRejected) {
  for (const std::string attr : {"dilations", "storage_order"}) {
    ModelBuilder b(11);
    auto& max = b.Node("MaxPool", {"data"}, {"max"}, "pool_node");
    SetInts(max, "kernel_shape", {2, 2});
    if (attr == "dilations") SetInts(max, "dilations", {2, 2});
    if (attr == "storage_order") SetInt(max, "storage_order", 1);
    testing::TempDir dir;
    const std::string error = ErrorOf(b.Save(dir));
    EXPECT_THAT(error, HasSubstr("node 'pool_node' (op 'MaxPool')"));
    EXPECT_THAT(error, HasSubstr(attr));
  }
}

TEST(OnnxImporterTest, SoftmaxDefaultsDependOnOpset) {
  for (const char* op : {"Softmax", "LogSoftmax"}) {
    for (int64_t opset : {11, 13}) {
      ModelBuilder b(opset);
      b.Node(op, {"data"}, {"prob"});
      testing::TempDir dir;
      const auto p = std::get<SoftmaxParams>(ImportOnnx(b.Save(dir)).layers.at(0).params);
      EXPECT_EQ(p.axis, opset < 13 ? 1 : -1);
      EXPECT_EQ(p.flatten_from_axis, opset < 13);
      EXPECT_EQ(p.log, std::string(op) == "LogSoftmax");
    }
  }
}

TEST(OnnxImporterTest, LrnDropoutIdentityLeakyRelu) {
  ModelBuilder b(12);
  auto& lrn = b.Node("LRN", {"data"}, {"norm"});
  SetInt(lrn, "size", 5);
  SetFloat(lrn, "alpha", 2e-4f);
  SetFloat(lrn, "bias", 2.0f);
  b.Node("Dropout", {"norm"}, {"drop", "mask"});
  b.Node("Identity", {"drop"}, {"same"});
  SetFloat(b.Node("LeakyRelu", {"same"}, {"leaky"}), "alpha", 0.1f);
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 4u);
  const auto& p = std::get<LRNParams>(def.layers[0].params);
  EXPECT_EQ(p.local_size, 5);
  EXPECT_FLOAT_EQ(p.alpha, 2e-4f);
  EXPECT_FLOAT_EQ(p.beta, 0.75f);
  EXPECT_FLOAT_EQ(p.k, 2.0f);
  EXPECT_EQ(def.layers[1].type, LayerType::kDropout);
  EXPECT_EQ(def.layers[2].type, LayerType::kIdentity);
  EXPECT_EQ(def.layers[3].type, LayerType::kReLU);
  EXPECT_FLOAT_EQ(std::get<ReLUParams>(def.layers[3].params).negative_slope, 0.1f);
}

TEST(OnnxImporterTest, ReadingASecondaryOutputIsRejected) {
  ModelBuilder b(12);
  b.Node("Dropout", {"data"}, {"drop", "mask"}, "drop_node");
  b.Node("Relu", {"mask"}, {"r"});
  testing::TempDir dir;
  const std::string error = ErrorOf(b.Save(dir));
  EXPECT_THAT(error, HasSubstr("node 'drop_node' (op 'Dropout')"));
  EXPECT_THAT(error, HasSubstr("'mask'"));
}

TEST(OnnxImporterTest, PadFromAttributesAndInputs) {
  for (int64_t opset : {10, 11}) {
    ModelBuilder b(opset, {1, 1, 2, 2});
    const std::vector<int64_t> pads = {0, 0, 1, 2, 0, 0, 3, 4};
    if (opset < 11) {
      auto& pad = b.Node("Pad", {"data"}, {"padded"});
      SetInts(pad, "pads", pads);
      SetFloat(pad, "value", -1.0f);
    } else {
      b.Ints("pads", {8}, pads);
      b.Floats("value", {}, {-1.0f});
      b.Node("Pad", {"data", "pads", "value"}, {"padded"});
    }
    testing::TempDir dir;
    const NetworkDef def = ImportOnnx(b.Save(dir));
    ASSERT_EQ(def.layers.size(), 1u);
    const auto& p = std::get<PadParams>(def.layers[0].params);
    EXPECT_EQ(p.pads, pads);
    EXPECT_EQ(p.value, -1.0f);
    EXPECT_EQ(InferShapes(def, def.input_shape).back(), (Shape{1, 1, 6, 8}));
  }
}

TEST(OnnxImporterTest, SqueezeAndUnsqueezeOfImageTensorsAreReshapes) {
  ModelBuilder b(13, {1, 4, 1, 1});
  b.Ints("hw", {2}, {2, 3});
  b.Node("Squeeze", {"data", "hw"}, {"sq"});
  b.Ints("last", {1}, {-1});
  b.Node("Unsqueeze", {"sq", "last"}, {"unsq"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 2u);
  EXPECT_EQ(std::get<ReshapeParams>(def.layers[0].params).shape, (Shape{0, 4}));
  EXPECT_EQ(std::get<ReshapeParams>(def.layers[1].params).shape, (Shape{0, 4, 1}));
  EXPECT_EQ(InferShapes(def, def.input_shape).back(), (Shape{1, 4, 1}));
}

TEST(OnnxImporterTest, SqueezingTheBatchIsRejected) {
  ModelBuilder b(11, {1, 4, 1, 1});
  b.Node("Squeeze", {"data"}, {"sq"}, "squeeze_all");  // no axes: would drop the batch of 1 too
  testing::TempDir dir;
  const std::string error = ErrorOf(b.Save(dir));
  EXPECT_THAT(error, HasSubstr("node 'squeeze_all' (op 'Squeeze')"));
  EXPECT_THAT(error, HasSubstr("batch"));
}

// ONNX's Flatten is 2-D: (d0 * ... * d(axis-1), rest). Found by the node tests
// (test_flatten_axis2: the importer gave 2x3x20 for 6x20).
TEST(OnnxImporterTest, FlattenBeyondAxis1IsRejectedUnlessTheMergedDimsAreOne) {
  for (int64_t axis : {2, -1}) {
    ModelBuilder b(13, {2, 3, 4, 5});
    SetInt(b.Node("Flatten", {"data"}, {"flat"}, "flatten"), "axis", axis);
    testing::TempDir dir;
    const std::string error = ErrorOf(b.Save(dir));
    EXPECT_THAT(error, HasSubstr("node 'flatten' (op 'Flatten')"));
    EXPECT_THAT(error, HasSubstr("merges the batch dimension")) << "axis " << axis;
  }
  ModelBuilder b(13, {2, 1, 1, 5});
  SetInt(b.Node("Flatten", {"data"}, {"flat"}), "axis", 3);
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  EXPECT_EQ(InferShapes(def, def.input_shape).back(), (Shape{2, 5}));
}

TEST(OnnxImporterTest, ConcatOfImageTensors) {
  ModelBuilder b(11);
  b.Node("Relu", {"data"}, {"a"});
  SetInt(b.Node("Concat", {"a", "data"}, {"cat"}), "axis", 1);
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 2u);
  EXPECT_EQ(def.layers[1].type, LayerType::kConcat);
  EXPECT_EQ(def.layers[1].inputs, (std::vector<std::string>{"a", "data"}));
  EXPECT_EQ(InferShapes(def, def.input_shape).back(), (Shape{1, 6, 8, 8}));
}

TEST(OnnxImporterTest, SymbolicBatchBecomesOne) {
  ModelBuilder b(13, {1, 3, 5, 5}, "image");
  auto* dim = b.graph()
                  ->mutable_input(0)
                  ->mutable_type()
                  ->mutable_tensor_type()
                  ->mutable_shape()
                  ->mutable_dim(0);
  dim->set_dim_param("batch");
  b.Node("Relu", {"image"}, {"r"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  EXPECT_EQ(def.input_name, "image");
  EXPECT_EQ(def.input_shape, (Shape{1, 3, 5, 5}));
  EXPECT_EQ(def.layers.at(0).inputs, std::vector<std::string>{"image"});
}

TEST(OnnxImporterTest, UnsupportedOpErrorNamesNodeAndOp) {
  ModelBuilder b(13);
  b.Node("Relu", {"data"}, {"r"});
  b.Node("Foo", {"r"}, {"foo_out"}, "my_foo");
  testing::TempDir dir;
  const std::string path = b.Save(dir);
  EXPECT_EQ(ErrorOf(path), path + ": node 'my_foo' (op 'Foo') is not supported");

  // A node without a name is named by its first output.
  b.graph()->mutable_node(1)->clear_name();
  b.Save(dir);
  EXPECT_THAT(ErrorOf(path), HasSubstr("node 'foo_out' (op 'Foo') is not supported"));
}

TEST(OnnxImporterTest, LoadTimeOnlyOpOnImageTensorIsRejected) {
  ModelBuilder b(13);
  b.Ints("idx", {}, {0});
  b.Node("ConstantOfShape", {"data"}, {"g"}, "fill_node");
  testing::TempDir dir;
  EXPECT_THAT(ErrorOf(b.Save(dir)), HasSubstr("node 'fill_node' (op 'ConstantOfShape') is not "
                                              "supported on tensors computed from the image"));
}

TEST(OnnxImporterTest, CorruptOrMissingFileErrorNamesFile) {
  testing::TempDir dir;
  const std::string garbage = (dir / "garbage.onnx").string();
  std::ofstream(garbage, std::ios::binary) << "this is not a protobuf \xff\xff\xff\xff";
  EXPECT_THAT(ErrorOf(garbage), HasSubstr(garbage + ": not"));

  ModelBuilder b(13);
  b.Floats("w", {16, 3, 3, 3}, Iota(16 * 27));
  b.Node("Conv", {"data", "w"}, {"c"});
  const std::string bytes = b.model().SerializeAsString();
  const std::string truncated = (dir / "truncated.onnx").string();
  std::ofstream(truncated, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  EXPECT_THAT(ErrorOf(truncated), HasSubstr(truncated + ": not"));

  const std::string missing = (dir / "missing.onnx").string();
  EXPECT_THAT(ErrorOf(missing), HasSubstr(missing + ": cannot open"));
}

TEST(OnnxImporterTest, OpsetOutsideSupportedRangeIsRejected) {
  for (int64_t opset : {6, 19}) {
    ModelBuilder b(opset);
    b.Node("Relu", {"data"}, {"r"});
    testing::TempDir dir;
    EXPECT_THAT(ErrorOf(b.Save(dir)), HasSubstr("opset " + std::to_string(opset)));
  }
}

TEST(OnnxImporterTest, OnlyTheFirstGraphInputIsTheImage) {
  ModelBuilder b(13);
  b.Floats("w", {2, 3, 1, 1}, Iota(6));
  b.graph()->add_input()->CopyFrom(b.graph()->input(0));  // weights listed as inputs (IR < 4)
  b.graph()->mutable_input(1)->set_name("w");
  b.graph()->add_input()->CopyFrom(b.graph()->input(0));
  b.graph()->mutable_input(2)->set_name("second");
  b.Node("Conv", {"data", "w"}, {"c"});
  testing::TempDir dir;
  const std::string path = b.Save(dir);
  EXPECT_EQ(ImportOnnx(path).input_name, "data");
  b.Node("Add", {"c", "second"}, {"sum"}, "add_node");
  b.Save(dir);
  EXPECT_THAT(ErrorOf(path),
              HasSubstr("node 'add_node' (op 'Add') reads the graph input 'second'"));
}

TEST(OnnxImporterTest, UnknownSpatialDimensionIsRejected) {
  ModelBuilder b(13);
  b.graph()
      ->mutable_input(0)
      ->mutable_type()
      ->mutable_tensor_type()
      ->mutable_shape()
      ->mutable_dim(2)
      ->set_dim_param("height");
  b.Node("Relu", {"data"}, {"r"});
  testing::TempDir dir;
  EXPECT_THAT(ErrorOf(b.Save(dir)), HasSubstr("'height'"));
}

// ---- Integration tests on the shared models --------------------------------------------------

std::filesystem::path Shared(const std::string& relative) {
  return testing::SharedDirIfPresent() / relative;
}

// The per-conv tables of ARCHITECTURE.md: tensor name -> "C x H x W".
std::map<std::string, Shape> ArchitectureTable(const std::filesystem::path& md) {
  std::ifstream in(md);
  std::map<std::string, Shape> table;
  const std::regex row(R"(^\| \d+ \| `([^`]+)` \| [^|]+ \| (\d+)x(\d+)x(\d+) \|)");
  for (std::string line; std::getline(in, line);) {
    std::smatch m;
    if (std::regex_search(line, m, row)) {
      table[m[1]] = {1, std::stoll(m[2]), std::stoll(m[3]), std::stoll(m[4])};
    }
  }
  return table;
}

std::map<std::string, int> OpTypes(const std::filesystem::path& path) {
  onnx::ModelProto model;
  std::ifstream in(path, std::ios::binary);
  EXPECT_TRUE(model.ParseFromIstream(&in));
  std::map<std::string, int> ops;
  for (const auto& node : model.graph().node()) ++ops[node.op_type()];
  return ops;
}

struct RealModel {
  std::string file;
  Shape input_shape;
  std::string input_name;
  Shape output_shape;
  size_t conv_count;
};

void CheckRealModel(const RealModel& m) {
  const std::filesystem::path path = Shared(m.file);
  std::ostringstream ops;
  for (const auto& [op, count] : OpTypes(path)) ops << " " << op << " x" << count;
  std::cout << m.file << " ops:" << ops.str() << "\n";

  const NetworkDef def = ImportOnnx(path.string());
  EXPECT_EQ(def.input_name, m.input_name);
  EXPECT_EQ(def.input_shape, m.input_shape);
  const std::vector<Shape> shapes = InferShapes(def, def.input_shape);
  EXPECT_EQ(shapes.back(), m.output_shape);
  size_t convs = 0;
  for (const LayerDef& layer : def.layers) convs += layer.type == LayerType::kConvolution;
  EXPECT_EQ(convs, m.conv_count);

  const auto table = ArchitectureTable(path.parent_path() / "ARCHITECTURE.md");
  EXPECT_EQ(table.size(), m.conv_count);
  for (const auto& [name, shape] : table) {
    const int index = def.FindLayer(name);
    ASSERT_GE(index, 0) << name;
    EXPECT_EQ(shapes[index + 1], shape) << name;
  }

  // OpenCV's own importer reads the same file and agrees on the output shape.
  cv::dnn::Net net = cv::dnn::readNetFromONNX(path.string());
  ASSERT_FALSE(net.empty());
  const std::vector<int> blob_shape(m.input_shape.begin(), m.input_shape.end());
  net.setInput(cv::Mat(blob_shape, CV_32F, cv::Scalar(0.5)));
  const cv::Mat out = net.forward();
  EXPECT_EQ(Shape(out.size.p, out.size.p + out.dims), m.output_shape);
}

TEST(OnnxImporterIntegrationTest, SqueezeNet) {
  VPRFILTER_REQUIRE_SHARED("models/squeezenet_v1.0/squeezenet_v1.0_dc.onnx");
  CheckRealModel(
      {"models/squeezenet_v1.0/squeezenet_v1.0_dc.onnx", {1, 3, 227, 227}, "data", {1, 1000}, 26});
  const NetworkDef def = ImportOnnx(Shared("models/squeezenet_v1.0/squeezenet_v1.0_dc.onnx"));
  const LayerDef& pool1 = def.layers.at(def.FindLayer("pool1"));
  EXPECT_TRUE(std::get<PoolingParams>(pool1.params).ceil_mode);
  const LayerDef& concat = def.layers.at(def.FindLayer("fire2/concat"));
  EXPECT_EQ(concat.type, LayerType::kConcat);
  EXPECT_EQ(concat.inputs,
            (std::vector<std::string>{"fire2/relu_conv1x1_2", "fire2/relu_conv3x3_2"}));
  EXPECT_EQ(def.layers.back().name, "prob");
  EXPECT_EQ(def.layers.back().type, LayerType::kSoftmax);
}

TEST(OnnxImporterIntegrationTest, MobileNetV2) {
  VPRFILTER_REQUIRE_SHARED("models/mobilenet_v2_1.0_224/mobilenet_v2_1.0_224_quant.onnx");
  CheckRealModel({"models/mobilenet_v2_1.0_224/mobilenet_v2_1.0_224_quant.onnx",
                  {1, 3, 224, 224},
                  "input",
                  {1, 1001},
                  53});
  const NetworkDef def =
      ImportOnnx(Shared("models/mobilenet_v2_1.0_224/mobilenet_v2_1.0_224_quant.onnx"));
  const int relu6 = def.FindLayer("MobilenetV2/Conv/Relu6");
  ASSERT_GE(relu6, 0);
  EXPECT_EQ(def.layers[relu6].type, LayerType::kClip);
  EXPECT_EQ(std::get<ClipParams>(def.layers[relu6].params).max, 6.0f);
  // TensorFlow's SAME padding of the stride-2 first conv: the extra pixel at the end.
  const int conv = def.FindLayer("MobilenetV2/Conv/Relu6__preact");
  ASSERT_GE(conv, 0);
  const auto& p = std::get<ConvolutionParams>(def.layers[conv].params);
  EXPECT_EQ(p.pad_top, 0);
  EXPECT_EQ(p.pad_bottom, 1);
  int adds = 0;
  for (const LayerDef& layer : def.layers) adds += layer.type == LayerType::kAdd;
  EXPECT_EQ(adds, 10);
}

TEST(OnnxImporterIntegrationTest, MobileNetV1) {
  VPRFILTER_REQUIRE_SHARED("models/mobilenet_v1_0.25_128/mobilenet_v1_0.25_128_quant.onnx");
  CheckRealModel({"models/mobilenet_v1_0.25_128/mobilenet_v1_0.25_128_quant.onnx",
                  {1, 3, 128, 128},
                  "input",
                  {1, 1001},
                  28});
  const NetworkDef def =
      ImportOnnx(Shared("models/mobilenet_v1_0.25_128/mobilenet_v1_0.25_128_quant.onnx"));
  const int dw = def.FindLayer("MobilenetV1/MobilenetV1/Conv2d_1_depthwise/Relu6__preact");
  ASSERT_GE(dw, 0);
  EXPECT_EQ(std::get<ConvolutionParams>(def.layers[dw].params).groups, 8);
  EXPECT_EQ(def.layers.back().name, "MobilenetV1/Predictions/Reshape_1");
}

}  // namespace
}  // namespace vprfilter
