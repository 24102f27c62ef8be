// Limits before allocation (Caffe): hostile prototxts and .caffemodel files are refused with an
// Error naming the file and layer, before the sizes they claim are allocated.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "protobuf_writer.h"
#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/importers/caffe_importer.h"

namespace vprfilter {
namespace {

using testing::ErrorMessageOf;
using ::testing::HasSubstr;
using testing::Pb;
using testing::TempDir;
using testing::WriteTestFile;

// BlobProto: shape = 7 (BlobShape.dim = 1), data = 5. LayerParameter: name = 1, blobs = 7.
Pb Blob(const std::vector<int64_t>& dims, const std::vector<float>& values) {
  return Pb().Message(7, Pb().PackedVarints(1, dims)).PackedFloats(5, values);
}
Pb Layer(const std::string& name, const std::vector<Pb>& blobs) {
  Pb layer;
  layer.Bytes(1, name);
  for (const Pb& blob : blobs) layer.Message(7, blob);
  return layer;
}

constexpr char kInput[] = "input: \"data\" input_dim: 1 input_dim: 2 input_dim: 8 input_dim: 8\n";

class CaffeLimits : public ::testing::Test {
 protected:
  std::string Prototxt(const std::string& body, const std::string& input = kInput) {
    return WriteTestFile(dir_ / "model.prototxt", input + body);
  }
  std::string ImportError(const std::string& body, const std::string& input = kInput) {
    const std::string path = Prototxt(body, input);
    return ErrorMessageOf([&] { ImportCaffePrototxt(path); });
  }
  std::string path() const { return (dir_ / "model.prototxt").string(); }
  TempDir dir_;
};

constexpr char kConv[] = R"(layer { name: "conv" type: "Convolution" bottom: "data" top: "conv"
  convolution_param { num_output: 3 kernel_size: 3 } })";

TEST_F(CaffeLimits, BlobDeclaringMoreElementsThanItHoldsIsRefused) {
  const std::string prototxt = Prototxt(kConv);
  const std::string model = (dir_ / "w.caffemodel").string();
  auto import = [&](const Pb& weights) {
    WriteTestFile(model, Pb().Message(100, Layer("conv", {weights, Blob({3}, {0, 0, 0})})).str());
    return ErrorMessageOf([&] { ImportCaffe(prototxt, model); });
  };
  const std::string where = model + ": layer 'conv' (Convolution): blob 0 (weights)";
  // 2^64 elements declared: the product overflows int64.
  EXPECT_EQ(import(Blob({int64_t{1} << 32, int64_t{1} << 32, 1, 1}, {})),
            where +
                " declared: shape 4294967296x4294967296x1x1 has more elements than int64 can "
                "count");
  // 9 x 10^12 declared (36 TB), 54 values present.
  EXPECT_EQ(import(Blob({1000000, 1000000, 3, 3}, std::vector<float>(54))),
            where +
                " declared: shape 1000000x1000000x3x3 has 9000000000000 elements, more than "
                "the limit of 17179869184");
  EXPECT_EQ(import(Blob({3, -2, 3, 3}, std::vector<float>(54))),
            where + " declared: shape 3x-2x3x3 has a negative dimension");
  // The right count, but not the data to go with it.
  EXPECT_EQ(import(Blob({3, 2, 3, 3}, std::vector<float>(5))),
            where + " has 5 values of shape 3x2x3x3, expected 54 (3x2x3x3)");
  EXPECT_EQ(import(Blob({3, 2, 3, 3}, std::vector<float>(54))), "");
}

TEST_F(CaffeLimits, MeanFileDeclaringAHugeShapeIsRefused) {
  const std::string mean = WriteTestFile(dir_ / "mean.binaryproto",
                                         Blob({3, 1000000, 1000000}, std::vector<float>(12)).str());
  EXPECT_EQ(ErrorMessageOf([&] { ReadBinaryprotoChannelMeans(mean); }),
            "Caffe mean file " + mean +
                ": shape 3x1000000x1000000 has 3000000000000 elements, more than the limit of "
                "17179869184");
  const std::string overflow = WriteTestFile(
      dir_ / "overflow.binaryproto", Blob({3, int64_t{1} << 32, int64_t{1} << 32}, {}).str());
  EXPECT_EQ(ErrorMessageOf([&] { ReadBinaryprotoChannelMeans(overflow); }),
            "Caffe mean file " + overflow +
                ": shape 3x4294967296x4294967296 has more elements than int64 can count");
}

TEST_F(CaffeLimits, HugeNumberOfLayersIsRefusedBeforeConversion) {
  std::string body;
  body.reserve(100001 * 64);
  for (int i = 0; i <= 100000; ++i) {
    body += "layer { name: \"r" + std::to_string(i) +
            "\" type: \"ReLU\" bottom: \"data\" top: \"data\" }\n";
  }
  EXPECT_EQ(ImportError(body), path() + ": declares 100001 layers, more than the limit of 100000");
}

TEST_F(CaffeLimits, CyclesAndUnproducedBlobsAreRefused) {
  // a reads b, b reads a: whichever comes first reads a blob no earlier layer produced.
  EXPECT_EQ(ImportError(R"(layer { name: "a" type: "ReLU" bottom: "b" top: "a" }
                           layer { name: "b" type: "ReLU" bottom: "a" top: "b" })"),
            path() + ": layer 'a' (ReLU): reads blob 'b', which no earlier layer produces");
  // A layer reading its own output (not in place: a different top).
  EXPECT_EQ(ImportError(R"(layer { name: "s" type: "ReLU" bottom: "s" top: "s" })"),
            path() + ": layer 's' (ReLU): reads blob 's', which no earlier layer produces");
}

TEST_F(CaffeLimits, DuplicateLayerNamesAreRefusedInPlaceBlobsAreNot) {
  EXPECT_EQ(ImportError(std::string(kConv) + R"(
    layer { name: "conv" type: "ReLU" bottom: "conv" top: "conv" })"),
            path() +
                ": duplicate layer name 'conv' (layer outputs are addressed by layer name, "
                "which must be unique)");
  // In-place layers reuse the blob name "conv" legally: each gets its own layer name.
  const std::string ok = Prototxt(std::string(kConv) + R"(
    layer { name: "relu" type: "ReLU" bottom: "conv" top: "conv" }
    layer { name: "drop" type: "Dropout" bottom: "conv" top: "conv" })");
  const NetworkDef def = ImportCaffePrototxt(ok);
  ASSERT_EQ(def.layers.size(), 3u);
  EXPECT_EQ(def.layers[2].inputs[0], "relu");
}

TEST_F(CaffeLimits, ZeroSizedDimensionsNameTheLayer) {
  EXPECT_EQ(ImportError(R"(layer { name: "c" type: "Convolution" bottom: "data" top: "c"
                                   convolution_param { num_output: 0 kernel_size: 3 } })"),
            path() + ": layer 'c' (Convolution): convolution_param.num_output must be positive");
  EXPECT_EQ(ImportError(R"(layer { name: "c" type: "Convolution" bottom: "data" top: "c"
                                   convolution_param { num_output: 4 kernel_size: 0 } })"),
            path() +
                ": layer 'c' (Convolution): kernel, stride, dilation and group must be "
                "positive");
  EXPECT_EQ(ImportError(R"(layer { name: "p" type: "Pooling" bottom: "data" top: "p"
                                   pooling_param { kernel_size: 0 } })"),
            path() + ": layer 'p' (Pooling): kernel and stride must be positive");
  EXPECT_EQ(ImportError(R"(layer { name: "fc" type: "InnerProduct" bottom: "data" top: "fc"
                                   inner_product_param { num_output: 0 } })"),
            path() +
                ": layer 'fc' (InnerProduct): inner_product_param.num_output must be "
                "positive");
  EXPECT_EQ(ImportError(kConv,
                        "input: \"data\" input_dim: 1 input_dim: 0 input_dim: 8 "
                        "input_dim: 8\n"),
            path() + ": input 'data' has shape 1x0x8x8; every dimension must be positive");
  EXPECT_EQ(ImportError(R"(layer { name: "in" type: "Input" top: "data"
                                   input_param { shape { dim: 1 dim: 3 dim: -4 dim: 4 } } })",
                        ""),
            path() + ": input 'data' has shape 1x3x-4x4; every dimension must be positive");
}

TEST_F(CaffeLimits, AbsurdSizesFromLayerParametersNameTheLayer) {
  // 4 x 10^9 output channels: the weights alone would be 432 GB.
  EXPECT_EQ(ImportError(R"(layer { name: "c" type: "Convolution" bottom: "data" top: "c"
                                   convolution_param { num_output: 4000000000 kernel_size: 3 } })"),
            path() +
                ": layer 'c' (Convolution) weights: shape 4000000000x2x3x3 has 72000000000 "
                "elements, more than the limit of 17179869184");
  // A pad of 4 x 10^9 on each side: 8 x 10^9 x 8 x 10^9 outputs per channel.
  EXPECT_EQ(ImportError(R"(layer { name: "c" type: "Convolution" bottom: "data" top: "c"
                                   convolution_param { num_output: 4 kernel_size: 1
                                                       pad: 4000000000 } })"),
            path() +
                ": layer 'c' (Convolution) output: shape 1x4x8000000008x8000000008 has more "
                "elements than int64 can count");
  EXPECT_EQ(ImportError(R"(layer { name: "r" type: "Reshape" bottom: "data" top: "r"
      reshape_param { shape { dim: 0 dim: 1000000000000 dim: 1000000000000 dim: -1 } } })"),
            path() + ": layer 'r' (Reshape): 1000000000000 * 1000000000000 overflows int64");
  EXPECT_EQ(ImportError(R"(layer { name: "fc" type: "InnerProduct" bottom: "data" top: "fc"
                                   inner_product_param { num_output: 1000000000 } })"),
            path() +
                ": layer 'fc' (InnerProduct) weights: shape 1000000000x128 has "
                "128000000000 elements, more than the limit of 17179869184");
}

}  // namespace
}  // namespace vprfilter
