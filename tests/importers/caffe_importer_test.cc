#include "vprfilter/importers/caffe_importer.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <opencv2/dnn.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "protobuf_writer.h"
#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/network/random_weights.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using testing::Pb;
using testing::TempDir;
using testing::WriteTestFile;

// The message of the Error that `f` throws ("" if it throws none).
template <typename F>
std::string ErrorOf(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Caffe's field numbers: BlobProto.shape = 7, .data = 5, BlobShape.dim = 1;
// LayerParameter.name = 1, .blobs = 7; NetParameter.layer = 100.
Pb Blob(const std::vector<int64_t>& dims, const std::vector<float>& values) {
  return Pb().Message(7, Pb().PackedVarints(1, dims)).PackedFloats(5, values);
}
Pb LegacyBlob(int n, int c, int h, int w, const std::vector<float>& values) {
  return Pb().Varint(1, n).Varint(2, c).Varint(3, h).Varint(4, w).PackedFloats(5, values);
}
Pb Layer(const std::string& name, const std::vector<Pb>& blobs) {
  Pb layer;
  layer.Bytes(1, name);
  for (const Pb& blob : blobs) layer.Message(7, blob);
  return layer;
}

constexpr char kSmallNet[] = R"(
name: "small"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 20
input_dim: 20
layer {
  name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
  param { lr_mult: 1 decay_mult: 1 }  # training-only fields are ignored
  convolution_param {
    num_output: 8 kernel_size: 3 stride: 2 pad: 1 group: 1
    weight_filler { type: "xavier" }
  }
}
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" relu_param { negative_slope: 0.1 } }
layer { name: "pool1" type: "Pooling" bottom: "conv1" top: "pool1"
        pooling_param { pool: AVE kernel_size: 3 stride: 2 } }
layer { name: "norm1" type: "LRN" bottom: "pool1" top: "norm1"
        lrn_param { local_size: 3 alpha: 0.001 beta: 0.5 } }
layer { name: "conv2" type: "Convolution" bottom: "norm1" top: "conv2"
        convolution_param { num_output: 4 kernel_h: 1 kernel_w: 3 pad_h: 0 pad_w: 1 group: 2
                            bias_term: false } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
layer { name: "drop2" type: "Dropout" bottom: "conv2" top: "conv2" }
layer { name: "fc" type: "InnerProduct" bottom: "conv2" top: "fc"
        inner_product_param { num_output: 5 } }
layer { name: "loss" type: "SoftmaxWithLoss" bottom: "fc" top: "loss" include { phase: TRAIN } }
layer { name: "prob" type: "Softmax" bottom: "fc" top: "prob" }
)";

TEST(CaffeImporterTest, ImportsLayersAndParameters) {
  TempDir dir;
  const std::string path = WriteTestFile(dir / "small.prototxt", kSmallNet);
  const NetworkDef def = ImportCaffePrototxt(path);
  EXPECT_EQ(def.name, "small");
  EXPECT_EQ(def.source_format, ModelFormat::kCaffe);
  EXPECT_THAT(def.source_files, ElementsAre(path));
  EXPECT_EQ(def.input_name, "data");
  EXPECT_THAT(def.input_shape, ElementsAre(1, 3, 20, 20));
  std::vector<std::string> names;
  for (const auto& layer : def.layers) names.push_back(layer.name);
  // The TRAIN-only loss layer is left out.
  EXPECT_THAT(names, ElementsAre("conv1", "relu1", "pool1", "norm1", "conv2", "relu2", "drop2",
                                 "fc", "prob"));

  const auto& conv1 = std::get<ConvolutionParams>(def.layers[0].params);
  EXPECT_EQ(def.layers[0].type, LayerType::kConvolution);
  EXPECT_EQ(def.layers[0].source_type, "Convolution");
  EXPECT_TRUE(def.layers[0].blobs.empty());
  EXPECT_EQ(conv1.out_channels, 8);
  EXPECT_EQ(conv1.kernel_h, 3);
  EXPECT_EQ(conv1.kernel_w, 3);
  EXPECT_EQ(conv1.stride_h, 2);
  EXPECT_EQ(conv1.pad_top, 1);
  EXPECT_EQ(conv1.pad_right, 1);
  EXPECT_TRUE(conv1.has_bias);
  EXPECT_FLOAT_EQ(std::get<ReLUParams>(def.layers[1].params).negative_slope, 0.1f);

  const auto& pool = std::get<PoolingParams>(def.layers[2].params);
  EXPECT_EQ(pool.method, PoolMethod::kAverage);
  EXPECT_TRUE(pool.ceil_mode);
  EXPECT_EQ(pool.divisor, PoolingParams::AverageDivisor::kCaffe);
  EXPECT_EQ(pool.kernel_h, 3);
  EXPECT_EQ(pool.stride_w, 2);
  EXPECT_EQ(pool.pad_top, 0);

  const auto& lrn = std::get<LRNParams>(def.layers[3].params);
  EXPECT_EQ(lrn.local_size, 3);
  EXPECT_FLOAT_EQ(lrn.alpha, 0.001f);
  EXPECT_FLOAT_EQ(lrn.beta, 0.5f);
  EXPECT_FLOAT_EQ(lrn.k, 1.0f);

  const auto& conv2 = std::get<ConvolutionParams>(def.layers[4].params);
  EXPECT_EQ(conv2.kernel_h, 1);
  EXPECT_EQ(conv2.kernel_w, 3);
  EXPECT_EQ(conv2.pad_top, 0);
  EXPECT_EQ(conv2.pad_left, 1);
  EXPECT_EQ(conv2.groups, 2);
  EXPECT_FALSE(conv2.has_bias);
  EXPECT_EQ(def.layers[6].type, LayerType::kDropout);

  const LayerDef& fc = def.layers[7];
  EXPECT_EQ(fc.type, LayerType::kInnerProduct);
  EXPECT_EQ(std::get<InnerProductParams>(fc.params).out_features, 5);
  EXPECT_TRUE(std::get<InnerProductParams>(fc.params).has_bias);
  EXPECT_TRUE(fc.blobs.empty());
  EXPECT_EQ(std::get<SoftmaxParams>(def.layers[8].params).axis, 1);
  EXPECT_FALSE(std::get<SoftmaxParams>(def.layers[8].params).flatten_from_axis);
}

TEST(CaffeImporterTest, InPlaceLayersAreAddressedByTheirName) {
  TempDir dir;
  const NetworkDef def = ImportCaffePrototxt(WriteTestFile(dir / "small.prototxt", kSmallNet));
  auto inputs = [&](const std::string& name) { return def.layers[def.FindLayer(name)].inputs; };
  EXPECT_THAT(inputs("conv1"), ElementsAre("data"));
  EXPECT_THAT(inputs("relu1"), ElementsAre("conv1"));
  EXPECT_THAT(inputs("pool1"), ElementsAre("relu1"));  // blob "conv1" after in-place relu1
  EXPECT_THAT(inputs("relu2"), ElementsAre("conv2"));
  EXPECT_THAT(inputs("drop2"), ElementsAre("relu2"));  // chained in-place layers
  EXPECT_THAT(inputs("fc"), ElementsAre("drop2"));
}

TEST(CaffeImporterTest, InputShapeAndInputLayerForms) {
  TempDir dir;
  const NetworkDef a = ImportCaffePrototxt(WriteTestFile(dir / "a.prototxt", R"(
input: "img"
input_shape { dim: 2 dim: 3 dim: 8 dim: 6 }
layer { name: "relu" type: "ReLU" bottom: "img" top: "relu" }
)"));
  EXPECT_EQ(a.input_name, "img");
  EXPECT_THAT(a.input_shape, ElementsAre(2, 3, 8, 6));
  EXPECT_THAT(a.layers.at(0).inputs, ElementsAre("img"));

  const NetworkDef b = ImportCaffePrototxt(WriteTestFile(dir / "b.prototxt", R"(
layer { name: "input" type: "Input" top: "data" input_param { shape { dim: 1 dim: 3 dim: 7 dim: 7 } } }
layer { name: "pool" type: "Pooling" bottom: "data" top: "pool" pooling_param { pool: MAX global_pooling: true } }
)"));
  EXPECT_EQ(b.input_name, "data");
  EXPECT_THAT(b.input_shape, ElementsAre(1, 3, 7, 7));
  ASSERT_EQ(b.layers.size(), 1u);
  EXPECT_THAT(b.layers[0].inputs, ElementsAre("data"));
  EXPECT_TRUE(std::get<PoolingParams>(b.layers[0].params).global);
}

TEST(CaffeImporterTest, ConcatEltwiseFlattenReshape) {
  TempDir dir;
  const NetworkDef def = ImportCaffePrototxt(WriteTestFile(dir / "m.prototxt", R"(
input: "data" input_dim: 1 input_dim: 4 input_dim: 3 input_dim: 3
layer { name: "a" type: "ReLU" bottom: "data" top: "a" }
layer { name: "sum" type: "Eltwise" bottom: "a" bottom: "data" top: "sum" }
layer { name: "cat" type: "Concat" bottom: "sum" bottom: "a" top: "cat" concat_param { concat_dim: 1 } }
layer { name: "cat2" type: "Concat" bottom: "cat" bottom: "cat" top: "cat2" concat_param { axis: -3 } }
layer { name: "flat" type: "Flatten" bottom: "cat2" top: "flat" }
layer { name: "shape" type: "Reshape" bottom: "flat" top: "shape" reshape_param { shape { dim: 0 dim: -1 dim: 3 } } }
)"));
  ASSERT_EQ(def.layers.size(), 6u);
  EXPECT_EQ(def.layers[1].type, LayerType::kAdd);
  EXPECT_THAT(def.layers[1].inputs, ElementsAre("a", "data"));
  EXPECT_EQ(std::get<ConcatParams>(def.layers[2].params).axis, 1);
  EXPECT_EQ(std::get<ConcatParams>(def.layers[3].params).axis, -3);
  EXPECT_EQ(std::get<FlattenParams>(def.layers[4].params).axis, 1);
  EXPECT_THAT(std::get<ReshapeParams>(def.layers[5].params).shape, ElementsAre(0, -1, 3));
  EXPECT_THAT(InferShapes(def, def.input_shape).back(), ElementsAre(1, 48, 3));
}

TEST(CaffeImporterTest, ErrorsNameTheFileLayerAndProblem) {
  TempDir dir;
  auto import = [&](const std::string& body) {
    const std::string path = WriteTestFile(dir / "model.prototxt",
                                           "input: \"data\" input_dim: 1 input_dim: 3 input_dim: 8 "
                                           "input_dim: 8\n" +
                                               body);
    return ErrorOf([&] { ImportCaffePrototxt(path); });
  };
  const std::string model = (dir / "model.prototxt").string();
  EXPECT_THAT(import(R"(layer { name: "up" type: "Deconvolution" bottom: "data" top: "up" })"),
              HasSubstr(model + ": layer 'up' has unsupported type 'Deconvolution'"));
  EXPECT_THAT(import(R"(layer { name: "py" type: "Python" bottom: "data" top: "py" })"),
              HasSubstr("layer 'py' has unsupported type 'Python'"));
  EXPECT_THAT(import(R"(layer { name: "r" type: "ReLU" bottom: "data" top: "r" }
                        layer { name: "r" type: "ReLU" bottom: "r" top: "r2" })"),
              HasSubstr("duplicate layer name 'r'"));
  EXPECT_THAT(import(R"(layer { name: "s" type: "ReLU" bottom: "data" top: "x" top: "y" })"),
              HasSubstr("layer 's' (ReLU): has 2 tops"));
  EXPECT_THAT(import(R"(layer { name: "r" type: "ReLU" bottom: "nothing" top: "r" })"),
              HasSubstr("reads blob 'nothing'"));
  EXPECT_THAT(import(R"(layer { name: "n" type: "LRN" bottom: "data" top: "n"
                                lrn_param { norm_region: WITHIN_CHANNEL } })"),
              HasSubstr("layer 'n' (LRN): norm_region WITHIN_CHANNEL is unsupported"));
  EXPECT_THAT(import(R"(layer { name: "e" type: "Eltwise" bottom: "data" bottom: "data" top: "e"
                                eltwise_param { operation: PROD } })"),
              HasSubstr("layer 'e' (Eltwise): only operation SUM is supported, not PROD"));
  EXPECT_THAT(import(R"(layer { name: "c" type: "Convolution" bottom: "data" top: "c"
                                convolution_param { num_output: 4 } })"),
              HasSubstr("layer 'c' (Convolution): expects a 2-D kernel"));
  EXPECT_THAT(import(R"(layer { name: "c" type: "Convolution" bottom: "data" top: "c"
                                convolution_param { num_output: 4 kernel_size: 9 } })"),
              HasSubstr(model + ": layer 'c'"));  // kernel larger than the input (shape check)
  // Syntax errors report the line (1-based): the body starts on line 2.
  EXPECT_THAT(import("layer {\n  name: \"x\"\n  type: \"ReLU\" bottom \"data\"\n}"),
              HasSubstr(model + ":4:"));
  EXPECT_THAT(ErrorOf([&] { ImportCaffePrototxt((dir / "missing.prototxt").string()); }),
              HasSubstr("missing.prototxt"));
  const std::string no_input = WriteTestFile(dir / "no_input.prototxt", "name: \"empty\"\n");
  EXPECT_THAT(ErrorOf([&] { ImportCaffePrototxt(no_input); }),
              HasSubstr(no_input + ": no network input"));
}

// conv -> BatchNorm (in place) -> Scale (in place) -> ReLU -> InnerProduct.
constexpr char kAffineNet[] = R"(
name: "affine"
input: "data"
input_shape { dim: 1 dim: 2 dim: 5 dim: 5 }
layer { name: "conv" type: "Convolution" bottom: "data" top: "conv"
        convolution_param { num_output: 3 kernel_size: 3 pad: 1 stride: 2 } }
layer { name: "bn" type: "BatchNorm" bottom: "conv" top: "conv" batch_norm_param { eps: 0.001 } }
layer { name: "scale" type: "Scale" bottom: "conv" top: "conv" scale_param { bias_term: true } }
layer { name: "relu" type: "ReLU" bottom: "conv" top: "conv" }
layer { name: "fc" type: "InnerProduct" bottom: "conv" top: "fc" inner_product_param { num_output: 4 } }
)";

TEST(CaffeImporterTest, BatchNormAndScaleBecomeChannelAffine) {
  TempDir dir;
  const std::string prototxt = WriteTestFile(dir / "affine.prototxt", kAffineNet);
  const NetworkDef def = ImportCaffePrototxt(prototxt);
  const LayerDef& bn = def.layers[def.FindLayer("bn")];
  const LayerDef& scale = def.layers[def.FindLayer("scale")];
  EXPECT_EQ(bn.type, LayerType::kChannelAffine);
  EXPECT_EQ(bn.source_type, "BatchNorm");
  EXPECT_THAT(bn.inputs, ElementsAre("conv"));
  EXPECT_EQ(scale.type, LayerType::kChannelAffine);
  EXPECT_THAT(scale.inputs, ElementsAre("bn"));
  EXPECT_THAT(def.layers[def.FindLayer("fc")].inputs, ElementsAre("relu"));

  // Caffe: mean and variance are divided by the moving-average factor (2 here), y = (x - mean)
  // / sqrt(variance + eps).
  const std::vector<float> w(3 * 2 * 3 * 3, 0.5f);
  const std::string caffemodel = WriteTestFile(
      dir / "affine.caffemodel",
      Pb().Message(100, Layer("conv", {Blob({3, 2, 3, 3}, w), Blob({3}, {1, 2, 3})}))
          .Message(100,
                   Layer("bn", {Blob({3}, {2, -4, 0}), Blob({3}, {6, 0.5f, 2}), Blob({1}, {2})}))
          .Message(100, Layer("scale", {Blob({3}, {1, 2, 3}), Blob({3}, {0.5f, 0, -1})}))
          .Message(100, Layer("fc", {LegacyBlob(1, 1, 4, 27, std::vector<float>(108, 1)),
                                     LegacyBlob(1, 1, 1, 4, {1, 2, 3, 4})}))
          .str());
  const NetworkDef loaded = ImportCaffe(prototxt, caffemodel);
  EXPECT_THAT(loaded.source_files, ElementsAre(prototxt, caffemodel));
  const LayerDef& bn2 = loaded.layers[loaded.FindLayer("bn")];
  ASSERT_EQ(bn2.blobs.size(), 2u);
  const double eps = 0.001;
  const double s0 = 1 / std::sqrt(3 + eps), s1 = 1 / std::sqrt(0.25 + eps),
               s2 = 1 / std::sqrt(1 + eps);
  EXPECT_NEAR(bn2.blobs[0].values()[0], s0, 1e-6);
  EXPECT_NEAR(bn2.blobs[0].values()[1], s1, 1e-6);
  EXPECT_NEAR(bn2.blobs[0].values()[2], s2, 1e-6);
  EXPECT_NEAR(bn2.blobs[1].values()[0], -1 * s0, 1e-6);
  EXPECT_NEAR(bn2.blobs[1].values()[1], 2 * s1, 1e-6);
  EXPECT_NEAR(bn2.blobs[1].values()[2], 0, 1e-6);
  const LayerDef& scale2 = loaded.layers[loaded.FindLayer("scale")];
  EXPECT_EQ(scale2.blobs[0].values(), (std::vector<float>{1, 2, 3}));
  EXPECT_EQ(scale2.blobs[1].values(), (std::vector<float>{0.5f, 0, -1}));
  const LayerDef& fc = loaded.layers[loaded.FindLayer("fc")];
  EXPECT_THAT(fc.blobs[0].shape(), ElementsAre(4, 27));  // legacy 1x1x4x27 stored as {O, I}
  EXPECT_THAT(fc.blobs[1].shape(), ElementsAre(4));
  EXPECT_THAT(loaded.layers[0].blobs[0].shape(), ElementsAre(3, 2, 3, 3));
}

TEST(CaffeImporterTest, BatchNormWithZeroFactorUsesZeroStatisticsLikeCaffe) {
  TempDir dir;
  const std::string prototxt = WriteTestFile(dir / "bn.prototxt", R"(
input: "data" input_dim: 1 input_dim: 2 input_dim: 1 input_dim: 1
layer { name: "bn" type: "BatchNorm" bottom: "data" top: "bn" }
)");
  const std::string caffemodel = WriteTestFile(
      dir / "bn.caffemodel",
      Pb().Message(100, Layer("bn", {Blob({2}, {5, 6}), Blob({2}, {7, 8}), Blob({1}, {0})})).str());
  const LayerDef bn = ImportCaffe(prototxt, caffemodel).layers.at(0);
  EXPECT_NEAR(bn.blobs[0].values()[1], 1 / std::sqrt(1e-5), 1e-2);  // default eps
  EXPECT_EQ(bn.blobs[1].values()[1], 0.0f);
}

// The weights of the V1 `layers` format (NetParameter.layers = 2, name = 4, blobs = 6).
TEST(CaffeImporterTest, ReadsLegacyV1Models) {
  TempDir dir;
  const std::string prototxt = WriteTestFile(dir / "v1.prototxt", R"(
input: "data" input_dim: 1 input_dim: 1 input_dim: 2 input_dim: 2
layer { name: "fc" type: "InnerProduct" bottom: "data" top: "fc"
        inner_product_param { num_output: 2 bias_term: false } }
)");
  const std::string caffemodel = WriteTestFile(
      dir / "v1.caffemodel",
      Pb().Message(2,
                   Pb().Bytes(4, "fc").Message(6, LegacyBlob(1, 1, 2, 4, {1, 2, 3, 4, 5, 6, 7, 8})))
          .str());
  const NetworkDef def = ImportCaffe(prototxt, caffemodel);
  ASSERT_EQ(def.layers[0].blobs.size(), 1u);
  EXPECT_THAT(def.layers[0].blobs[0].shape(), ElementsAre(2, 4));
  EXPECT_EQ(def.layers[0].blobs[0].values()[5], 6.0f);
}

TEST(CaffeImporterTest, WeightErrorsNameTheModelLayerAndCounts) {
  TempDir dir;
  const std::string prototxt = WriteTestFile(dir / "affine.prototxt", kAffineNet);
  const std::string model = (dir / "w.caffemodel").string();
  auto import = [&](const Pb& net) {
    WriteTestFile(model, net.str());
    return ErrorOf([&] { ImportCaffe(prototxt, model); });
  };
  const Pb conv = Layer("conv", {Blob({3, 2, 3, 3}, std::vector<float>(54)), Blob({3}, {0, 0, 0})});
  const Pb bn = Layer("bn", {Blob({3}, {0, 0, 0}), Blob({3}, {1, 1, 1}), Blob({1}, {1})});
  const Pb scale = Layer("scale", {Blob({3}, {1, 1, 1}), Blob({3}, {0, 0, 0})});
  const Pb fc = Layer("fc", {Blob({4, 27}, std::vector<float>(108)), Blob({4}, {0, 0, 0, 0})});
  // A complete model, with an extra layer that the prototxt does not have (ignored).
  WriteTestFile(model, Pb().Message(100, conv)
                           .Message(100, bn)
                           .Message(100, scale)
                           .Message(100, fc)
                           .Message(100, Layer("unused", {Blob({1}, {1})}))
                           .str());
  EXPECT_NO_THROW(ImportCaffe(prototxt, model));

  EXPECT_THAT(import(Pb().Message(100, conv).Message(100, bn).Message(100, scale)),
              HasSubstr(model + ": layer 'fc' (InnerProduct) has 0 blobs in the file, expected 2 "
                                "(weights 4x27, bias 4)"));
  const Pb short_conv =
      Layer("conv", {Blob({3, 2, 3, 2}, std::vector<float>(36)), Blob({3}, {0, 0, 0})});
  EXPECT_THAT(
      import(Pb().Message(100, short_conv).Message(100, bn).Message(100, scale).Message(100, fc)),
      HasSubstr(model + ": layer 'conv' (Convolution): blob 0 (weights) has 36 values of shape "
                        "3x2x3x2, expected 54 (3x2x3x3)"));
  const Pb scale_no_bias = Layer("scale", {Blob({3}, {1, 1, 1})});
  EXPECT_THAT(
      import(Pb().Message(100, conv).Message(100, bn).Message(100, scale_no_bias).Message(100, fc)),
      HasSubstr("layer 'scale' (Scale) has 1 blobs in the file, expected 2"));
}

TEST(CaffeImporterTest, TruncatedOrMissingModelIsAnErrorNamingTheFile) {
  TempDir dir;
  const std::string prototxt = WriteTestFile(dir / "affine.prototxt", kAffineNet);
  NetworkDef def = ImportCaffePrototxt(prototxt);
  FillRandomWeights(def, 1);
  const std::string model = (dir / "full.caffemodel").string();
  WriteCaffeModel(def, model);
  std::ifstream in(model, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string truncated =
      WriteTestFile(dir / "half.caffemodel", bytes.substr(0, bytes.size() / 2));
  EXPECT_THAT(ErrorOf([&] { ImportCaffe(prototxt, truncated); }),
              HasSubstr("cannot parse Caffe model " + truncated));
  const std::string garbage = WriteTestFile(dir / "garbage.caffemodel", std::string(100, '\xff'));
  EXPECT_THAT(ErrorOf([&] { ImportCaffe(prototxt, garbage); }), HasSubstr(garbage));
  const std::string missing = (dir / "missing.caffemodel").string();
  EXPECT_THAT(ErrorOf([&] { ImportCaffe(prototxt, missing); }), HasSubstr(missing));
}

TEST(CaffeImporterTest, WritingAModelWithoutWeightsIsAnError) {
  TempDir dir;
  const NetworkDef def = ImportCaffePrototxt(WriteTestFile(dir / "affine.prototxt", kAffineNet));
  const std::string model = (dir / "empty.caffemodel").string();
  EXPECT_THAT(ErrorOf([&] { WriteCaffeModel(def, model); }),
              HasSubstr(model + ": layer 'conv' (Convolution) has no weights to write"));
  EXPECT_FALSE(std::filesystem::exists(model));
}

// Naive reference of kAffineNet from the NetworkDef's blobs, to check what OpenCV computes.
std::vector<float> ReferenceAffineNet(const NetworkDef& def, const std::vector<float>& x) {
  const auto& conv = def.layers[def.FindLayer("conv")].blobs;
  const auto& bn = def.layers[def.FindLayer("bn")].blobs;
  const auto& scale = def.layers[def.FindLayer("scale")].blobs;
  const auto& fc = def.layers[def.FindLayer("fc")].blobs;
  std::vector<float> act(27);
  for (int o = 0; o < 3; ++o) {
    for (int y = 0; y < 3; ++y) {
      for (int xx = 0; xx < 3; ++xx) {
        double sum = conv[1].values()[o];
        for (int c = 0; c < 2; ++c) {
          for (int ky = 0; ky < 3; ++ky) {
            for (int kx = 0; kx < 3; ++kx) {
              const int iy = y * 2 - 1 + ky, ix = xx * 2 - 1 + kx;
              if (iy < 0 || iy >= 5 || ix < 0 || ix >= 5) continue;
              sum += conv[0].values()[((o * 2 + c) * 3 + ky) * 3 + kx] * x[(c * 5 + iy) * 5 + ix];
            }
          }
        }
        sum = bn[0].values()[o] * sum + bn[1].values()[o];
        sum = scale[0].values()[o] * sum + scale[1].values()[o];
        act[(o * 3 + y) * 3 + xx] = static_cast<float>(std::max(sum, 0.0));
      }
    }
  }
  std::vector<float> out(4);
  for (int o = 0; o < 4; ++o) {
    double sum = fc[1].values()[o];
    for (int i = 0; i < 27; ++i) sum += fc[0].values()[o * 27 + i] * act[i];
    out[o] = static_cast<float>(sum);
  }
  return out;
}

TEST(CaffeImporterTest, RandomWeightsRoundTripAndOpenCvAgrees) {
  TempDir dir;
  const std::string prototxt = WriteTestFile(dir / "affine.prototxt", kAffineNet);
  NetworkDef def = ImportCaffePrototxt(prototxt);
  FillRandomWeights(def, 7);
  const std::string model = (dir / "affine.caffemodel").string();
  WriteCaffeModel(def, model);

  const NetworkDef loaded = ImportCaffe(prototxt, model);
  ASSERT_EQ(loaded.layers.size(), def.layers.size());
  for (size_t i = 0; i < def.layers.size(); ++i) {
    const auto& want = def.layers[i].blobs;
    const auto& got = loaded.layers[i].blobs;
    ASSERT_EQ(got.size(), want.size()) << def.layers[i].name;
    for (size_t j = 0; j < want.size(); ++j) {
      EXPECT_EQ(got[j].shape(), want[j].shape()) << def.layers[i].name;
      if (def.layers[i].source_type == "BatchNorm") {
        // Written as mean/variance and recomputed: equal up to float rounding.
        for (int64_t k = 0; k < want[j].size(); ++k) {
          EXPECT_NEAR(got[j].values()[k], want[j].values()[k], 1e-5) << def.layers[i].name;
        }
      } else {
        EXPECT_EQ(got[j].values(), want[j].values()) << def.layers[i].name;  // bit-identical
      }
    }
  }

  cv::dnn::Net net = cv::dnn::readNetFromCaffe(prototxt, model);
  ASSERT_FALSE(net.empty());
  std::vector<float> x(2 * 5 * 5);
  for (size_t i = 0; i < x.size(); ++i) x[i] = std::sin(0.7 * i);
  const int dims[] = {1, 2, 5, 5};
  net.setInput(cv::Mat(4, dims, CV_32F, x.data()));
  const cv::Mat out = net.forward("fc");
  ASSERT_EQ(out.total(), 4u);
  const std::vector<float> want = ReferenceAffineNet(def, x);
  for (int i = 0; i < 4; ++i)
    EXPECT_NEAR(out.ptr<float>()[i], want[i], 1e-4 * (1 + std::abs(want[i])));
}

TEST(CaffeImporterTest, ReadsBinaryprotoChannelMeans) {
  TempDir dir;
  const std::string a =
      WriteTestFile(dir / "a.binaryproto", LegacyBlob(1, 2, 1, 2, {1, 2, 10, 30}).str());
  EXPECT_THAT(ReadBinaryprotoChannelMeans(a), ElementsAre(1.5f, 20.0f));
  const std::string b = WriteTestFile(dir / "b.binaryproto", Blob({3, 1, 1}, {4, 5, 6}).str());
  EXPECT_THAT(ReadBinaryprotoChannelMeans(b), ElementsAre(4.0f, 5.0f, 6.0f));
  const std::string bad = WriteTestFile(dir / "bad.binaryproto", Blob({2, 2}, {1, 2, 3, 4}).str());
  EXPECT_THAT(ErrorOf([&] { ReadBinaryprotoChannelMeans(bad); }), HasSubstr(bad));
}

// --- Integration tests on the models in ../shared -------------------------------------------

TEST(CaffeImporterSharedTest, SqueezeNetWithWeights) {
  VPRFILTER_REQUIRE_SHARED("models/squeezenet_v1.0/SqueezeNet_deploy.prototxt");
  const auto dir = testing::SharedDirIfPresent() / "models/squeezenet_v1.0";
  const NetworkDef def = ImportCaffe((dir / "SqueezeNet_deploy.prototxt").string(),
                                     (dir / "squeezenet_v1.0_dc.caffemodel").string());
  EXPECT_EQ(def.layers.size(), 65u);
  const int conv1 = def.FindLayer("conv1");
  const int relu1 = def.FindLayer("relu_conv1");
  ASSERT_GE(conv1, 0);
  ASSERT_GE(relu1, 0);
  EXPECT_NE(conv1, relu1);
  EXPECT_THAT(def.layers[def.FindLayer("pool1")].inputs, ElementsAre("relu_conv1"));
  EXPECT_THAT(def.layers[def.FindLayer("fire9/concat")].inputs,
              ElementsAre("fire9/relu_conv1x1_2", "fire9/relu_conv3x3_2"));
  EXPECT_THAT(def.layers[conv1].blobs.at(0).shape(), ElementsAre(96, 3, 7, 7));
  EXPECT_THAT(def.layers[conv1].blobs.at(1).shape(), ElementsAre(96));
  const auto shapes = InferShapes(def, def.input_shape);
  EXPECT_THAT(shapes[def.FindLayer("fire9/concat") + 1], ElementsAre(1, 512, 13, 13));
  EXPECT_THAT(shapes.back(), ElementsAre(1, 1000, 1, 1));
  double sum = 0;
  for (float v : def.layers[conv1].blobs[0].values()) sum += std::abs(v);
  EXPECT_GT(sum, 0.0);

  // OpenCV's own Caffe reader sees the same values.
  cv::dnn::Net net = cv::dnn::readNetFromCaffe((dir / "SqueezeNet_deploy.prototxt").string(),
                                               (dir / "squeezenet_v1.0_dc.caffemodel").string());
  for (const char* name : {"conv1", "fire5/conv3x3_2", "conv_final"}) {
    const auto& blobs = def.layers[def.FindLayer(name)].blobs;
    for (int j = 0; j < 2; ++j) {
      const cv::Mat param = net.getParam(name, j);
      ASSERT_EQ(static_cast<int64_t>(param.total()), blobs[j].size()) << name;
      EXPECT_TRUE(
          std::equal(blobs[j].values().begin(), blobs[j].values().end(), param.ptr<float>()))
          << name << " blob " << j;
    }
  }

  // Written back and read again: bit-identical.
  TempDir tmp;
  const std::string copy = (tmp / "squeezenet_copy.caffemodel").string();
  WriteCaffeModel(def, copy);
  const NetworkDef again = ImportCaffe((dir / "SqueezeNet_deploy.prototxt").string(), copy);
  for (size_t i = 0; i < def.layers.size(); ++i) {
    ASSERT_EQ(again.layers[i].blobs.size(), def.layers[i].blobs.size());
    for (size_t j = 0; j < def.layers[i].blobs.size(); ++j) {
      EXPECT_EQ(again.layers[i].blobs[j].values(), def.layers[i].blobs[j].values());
    }
  }
}

TEST(CaffeImporterSharedTest, HybridNetWithRandomWeightsLoadsInOpenCv) {
  VPRFILTER_REQUIRE_SHARED("models/hybridnet_architecture/HybridNet_deploy.prototxt");
  const std::string prototxt =
      (testing::SharedDirIfPresent() / "models/hybridnet_architecture/HybridNet_deploy.prototxt")
          .string();
  NetworkDef def = ImportCaffePrototxt(prototxt);
  EXPECT_EQ(def.layers.size(), 22u);
  EXPECT_THAT(def.input_shape, ElementsAre(10, 3, 227, 227));
  EXPECT_THAT(def.layers[def.FindLayer("pool2")].inputs, ElementsAre("relu2"));
  FillRandomWeights(def, 2017);
  EXPECT_THAT(def.layers[def.FindLayer("conv2")].blobs[0].shape(), ElementsAre(256, 48, 5, 5));
  EXPECT_THAT(def.layers[def.FindLayer("fc7_new")].blobs[0].shape(), ElementsAre(4096, 9216));

  TempDir dir;
  const std::string model = (dir / "hybridnet_random.caffemodel").string();
  WriteCaffeModel(def, model);
  cv::dnn::Net net = cv::dnn::readNetFromCaffe(prototxt, model);
  ASSERT_FALSE(net.empty());
  const int dims[] = {1, 3, 227, 227};
  cv::Mat input(4, dims, CV_32F);
  cv::randu(input, -100.0, 100.0);
  net.setInput(input);
  const cv::Mat prob = net.forward();
  ASSERT_EQ(prob.total(), 2543u);
  EXPECT_NEAR(cv::sum(prob)[0], 1.0, 1e-3);
}

}  // namespace
}  // namespace vprfilter
