// Limits before allocation (ONNX): initializers whose dims or data lengths are hostile, duplicate
// or missing tensor names, zero-sized dimensions and absurd sizes computed from node attributes
// are refused with an Error naming the file and the tensor or node.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <onnx/onnx_pb.h>

#include <cstdint>
#include <fstream>
#include <string>
#include <vector>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/importers/onnx_importer.h"

namespace vprfilter {
namespace {

using testing::ErrorMessageOf;
using ::testing::HasSubstr;
using testing::TempDir;

// A ModelProto built in code: one float image input (opset 13), nodes, initializers.
class Model {
 public:
  explicit Model(const Shape& input = {1, 3, 8, 8}) {
    model_.set_ir_version(7);
    auto* op = model_.add_opset_import();
    op->set_domain("");
    op->set_version(13);
    auto* in = graph()->add_input();
    in->set_name("data");
    auto* type = in->mutable_type()->mutable_tensor_type();
    type->set_elem_type(onnx::TensorProto::FLOAT);
    for (int64_t d : input) type->mutable_shape()->add_dim()->set_dim_value(d);
  }
  onnx::GraphProto* graph() { return model_.mutable_graph(); }

  onnx::NodeProto& Node(const std::string& op, const std::vector<std::string>& inputs,
                        const std::vector<std::string>& outputs) {
    auto* node = graph()->add_node();
    node->set_op_type(op);
    node->set_name(outputs[0] + "_node");
    for (const auto& i : inputs) node->add_input(i);
    for (const auto& o : outputs) node->add_output(o);
    return *node;
  }
  // An initializer with the given dims and `count` float values, as raw_data or float_data.
  onnx::TensorProto& Floats(const std::string& name, const Shape& dims, size_t count,
                            bool raw = true) {
    auto* t = graph()->add_initializer();
    t->set_name(name);
    t->set_data_type(onnx::TensorProto::FLOAT);
    for (int64_t d : dims) t->add_dims(d);
    if (raw) {
      t->set_raw_data(std::string(count * sizeof(float), '\0'));
    } else {
      for (size_t i = 0; i < count; ++i) t->add_float_data(0.0f);
    }
    return *t;
  }
  void Ints(const std::string& name, const std::vector<int64_t>& values) {
    auto* t = graph()->add_initializer();
    t->set_name(name);
    t->set_data_type(onnx::TensorProto::INT64);
    t->add_dims(static_cast<int64_t>(values.size()));
    for (int64_t v : values) t->add_int64_data(v);
  }
  std::string Save(const TempDir& dir) {
    const std::string path = (dir / "model.onnx").string();
    std::ofstream out(path, std::ios::binary);
    EXPECT_TRUE(model_.SerializeToOstream(&out));
    return path;
  }
  std::string ImportError(const TempDir& dir) {
    const std::string path = Save(dir);
    return ErrorMessageOf([&] { ImportOnnx(path); });
  }

 private:
  onnx::ModelProto model_;
};

// data -> Conv(w) -> "conv"; `w` is added by the caller.
Model ConvModel() {
  Model m;
  m.Node("Conv", {"data", "w"}, {"conv"});
  return m;
}

TEST(OnnxLimits, InitializerDimsNegativeOrOverflowingOrHuge) {
  TempDir dir;
  const std::string path = (dir / "model.onnx").string();
  {
    Model m = ConvModel();
    m.Floats("w", {4, -3, 3, 3}, 0);
    EXPECT_EQ(m.ImportError(dir),
              path + ": initializer 'w': shape 4x-3x3x3 has a negative dimension");
  }
  {
    Model m = ConvModel();
    m.Floats("w", {int64_t{1} << 32, int64_t{1} << 32, 3, 3}, 0);
    EXPECT_EQ(m.ImportError(dir), path +
                                      ": initializer 'w': shape 4294967296x4294967296x3x3 has "
                                      "more elements than int64 can count");
  }
  {
    // 4 x 10^12 floats declared (16 TB), 36 bytes of data.
    Model m = ConvModel();
    m.Floats("w", {1000000, 1000000, 2, 2}, 9);
    EXPECT_EQ(m.ImportError(dir), path +
                                      ": initializer 'w': shape 1000000x1000000x2x2 has "
                                      "4000000000000 elements, more than the limit of "
                                      "17179869184");
  }
}

TEST(OnnxLimits, InitializerDataLengthMustMatchItsDims) {
  TempDir dir;
  const std::string path = (dir / "model.onnx").string();
  {
    Model m = ConvModel();
    m.Floats("w", {4, 3, 3, 3}, 100, /*raw=*/true);
    EXPECT_EQ(m.ImportError(dir), path +
                                      ": initializer 'w': raw data holds 400 bytes, expected "
                                      "108 elements of 4 bytes");
  }
  {
    Model m = ConvModel();
    m.Floats("w", {4, 3, 3, 3}, 107, /*raw=*/false);
    EXPECT_EQ(m.ImportError(dir),
              path + ": initializer 'w': holds 107 values, its shape needs 108");
  }
  {
    Model m = ConvModel();
    m.Floats("w", {4, 3, 3, 3}, 108);
    EXPECT_EQ(m.ImportError(dir), "");
  }
}

TEST(OnnxLimits, DuplicateTensorNamesAreRefused) {
  TempDir dir;
  const std::string path = (dir / "model.onnx").string();
  {
    Model m;
    m.Node("Relu", {"data"}, {"y"});
    m.Node("Relu", {"y"}, {"y"}).set_name("again");
    EXPECT_EQ(m.ImportError(dir),
              path +
                  ": node 'again' (op 'Relu') writes tensor 'y', which an initializer, the "
                  "graph input or an earlier node already produces (tensor names must be "
                  "unique)");
  }
  {
    Model m = ConvModel();
    m.Floats("w", {4, 3, 3, 3}, 108);
    m.Node("Relu", {"conv"}, {"w"});
    EXPECT_THAT(m.ImportError(dir), HasSubstr(path + ": node 'w_node' (op 'Relu') writes tensor "
                                                     "'w', which an initializer"));
  }
  {
    Model m;
    m.Node("Relu", {"data"}, {"data"});
    EXPECT_THAT(m.ImportError(dir), HasSubstr("node 'data_node' (op 'Relu') writes tensor 'data'"));
  }
  {
    Model m = ConvModel();
    m.Floats("w", {4, 3, 3, 3}, 108);
    m.Floats("w", {4, 3, 3, 3}, 108);
    EXPECT_EQ(m.ImportError(dir),
              path + ": initializer 'w' is declared twice (tensor names must be unique)");
  }
}

TEST(OnnxLimits, NodesReadingTensorsThatDoNotExist) {
  TempDir dir;
  const std::string path = (dir / "model.onnx").string();
  Model m;
  m.Node("Relu", {"data"}, {"a"});
  m.Node("Add", {"a", "ghost"}, {"b"});
  EXPECT_EQ(m.ImportError(dir), path +
                                    ": node 'b_node' (op 'Add') reads 'ghost', which no earlier "
                                    "node produces (the graph must be topologically sorted)");
}

TEST(OnnxLimits, HugeNumberOfNodesIsRefused) {
  TempDir dir;
  const std::string path = (dir / "model.onnx").string();
  Model m;
  std::string previous = "data";
  for (int i = 0; i <= 100000; ++i) {
    std::string name = "r";  // appended, not "r" + ...: GCC 12 warns falsely (-Wrestrict)
    name += std::to_string(i);
    m.Node("Relu", {previous}, {name});
    previous = name;
  }
  EXPECT_EQ(m.ImportError(dir), path + ": has 100001 nodes, more than the limit of 100000");
}

TEST(OnnxLimits, ZeroSizedDimensionsNameTheNodeOrTensor) {
  TempDir dir;
  const std::string path = (dir / "model.onnx").string();
  {
    Model m = ConvModel();
    m.Floats("w", {0, 3, 3, 3}, 0);
    EXPECT_EQ(m.ImportError(dir),
              path + ": layer 'conv' (Conv): needs a positive number of output channels, got 0");
  }
  {
    Model m = ConvModel();
    m.Floats("w", {4, 3, 0, 3}, 0);
    EXPECT_EQ(m.ImportError(dir), path +
                                      ": layer 'conv' (Conv): kernel 0, stride 1 and dilation "
                                      "1 must be positive");
  }
  {
    Model m({1, 0, 8, 8});
    m.Node("Relu", {"data"}, {"y"});
    EXPECT_EQ(m.ImportError(dir), path +
                                      ": graph input 'data' has dimension 1 of size 0; every "
                                      "dimension must be positive");
  }
}

TEST(OnnxLimits, AbsurdSizesFromAttributesAndShapesNameTheNode) {
  TempDir dir;
  const std::string path = (dir / "model.onnx").string();
  {
    // Reshape of the image to 1 x 10^12 x 10^12.
    Model m;
    m.Ints("target", {1, 1000000000000, 1000000000000});
    m.Node("Reshape", {"data", "target"}, {"r"});
    EXPECT_EQ(m.ImportError(dir),
              path + ": layer 'r' (Reshape): 1000000000000 * 1000000000000 overflows int64");
  }
  {
    // A pad of 10^15 on each spatial side.
    Model m;
    const int64_t p = 1000000000000000;
    m.Ints("pads", {0, 0, p, p, 0, 0, p, p});
    m.Node("Pad", {"data", "pads"}, {"padded"});
    EXPECT_EQ(m.ImportError(dir), path +
                                      ": layer 'padded' (Pad) output: shape "
                                      "1x3x2000000000000008x2000000000000008 has more elements "
                                      "than int64 can count");
  }
  {
    // A convolution with 10^12 output channels (its weights declared, not present).
    Model m = ConvModel();
    m.Floats("w", {1000000000000, 3, 1, 1}, 0);
    EXPECT_THAT(m.ImportError(dir),
                HasSubstr(path + ": initializer 'w': shape 1000000000000x3x1x1 has "
                                 "3000000000000 elements, more than the limit"));
  }
  {
    // ConstantOfShape folded at load time: 10^12 zeros.
    Model m;
    m.Ints("shape", {1000000, 1000000});
    m.Node("ConstantOfShape", {"shape"}, {"zeros"});
    m.Node("Relu", {"data"}, {"y"});
    EXPECT_EQ(m.ImportError(dir), path +
                                      ": node 'zeros_node' (op 'ConstantOfShape') output: "
                                      "shape 1000000x1000000 has 1000000000000 elements, more "
                                      "than the limit of 17179869184");
  }
  {
    // A broadcast of two long vectors: (10^6, 1) + (1, 10^6).
    Model m;
    m.Floats("a", {1000000, 1}, 1000000);
    m.Floats("b", {1, 1000000}, 1000000);
    m.Node("Add", {"a", "b"}, {"sum"});
    m.Node("Relu", {"data"}, {"y"});
    EXPECT_EQ(m.ImportError(dir), path +
                                      ": node 'sum_node' (op 'Add') output: shape "
                                      "1000000x1000000 has 1000000000000 elements, more than "
                                      "the limit of 17179869184");
  }
}

}  // namespace
}  // namespace vprfilter
