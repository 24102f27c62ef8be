// Writes the binary seeds of the fuzz corpora (the text ones are hand-written in corpus/) into
// <out>/<target>/: valid files each target's reader accepts, small, so that mutations reach past
// the first check. Run by the fuzz_seeds test (a fixture of the regression tests) and by
// scripts/check_sanitizers.sh.
//
//   make_seeds <out> [target...]   (a folder is made for every target named, seeds or not)

#include <matio.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <onnx/onnx_pb.h>

#include "fuzz_support.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/facade/place_database.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/random_weights.h"

namespace fs = std::filesystem;
using namespace vprfilter;

namespace {

void Caffemodel(const fs::path& dir) {
  const std::string prototxt = (dir / "seed.prototxt").string();
  std::ofstream(prototxt) << fuzz::kCaffemodelPrototxt;
  NetworkDef def = ImportCaffePrototxt(prototxt);
  FillRandomWeights(def, 1);
  WriteCaffeModel(def, (dir / "fuzz.caffemodel").string());
  fs::remove(prototxt);
}

void AddTensor(onnx::GraphProto& graph, const std::string& name, const Shape& shape) {
  auto* t = graph.add_initializer();
  t->set_name(name);
  t->set_data_type(onnx::TensorProto::FLOAT);
  int64_t n = 1;
  for (int64_t d : shape) {
    t->add_dims(d);
    n *= d;
  }
  for (int64_t i = 0; i < n; ++i) t->add_float_data(0.01f * static_cast<float>(i % 13) - 0.05f);
}

onnx::NodeProto& AddNode(onnx::GraphProto& graph, const std::string& op,
                         const std::vector<std::string>& inputs, const std::string& output) {
  auto* node = graph.add_node();
  node->set_op_type(op);
  node->set_name(output + "_node");
  for (const auto& i : inputs) node->add_input(i);
  node->add_output(output);
  return *node;
}

void Ints(onnx::NodeProto& node, const std::string& name, const std::vector<int64_t>& values) {
  auto* a = node.add_attribute();
  a->set_name(name);
  a->set_type(onnx::AttributeProto::INTS);
  for (int64_t v : values) a->add_ints(v);
}

// Conv -> BatchNormalization -> Relu -> MaxPool -> Conv (grouped) -> Clip -> GlobalAveragePool
// -> Flatten -> Gemm, opset 11, on a 1 x 3 x 16 x 16 input.
void Onnx(const fs::path& dir) {
  onnx::ModelProto model;
  model.set_ir_version(7);
  model.add_opset_import()->set_version(11);
  onnx::GraphProto& g = *model.mutable_graph();
  g.set_name("fuzz");
  auto* in = g.add_input();
  in->set_name("data");
  auto* type = in->mutable_type()->mutable_tensor_type();
  type->set_elem_type(onnx::TensorProto::FLOAT);
  for (int64_t d : {1, 3, 16, 16}) type->mutable_shape()->add_dim()->set_dim_value(d);
  AddTensor(g, "w1", {8, 3, 3, 3});
  AddTensor(g, "b1", {8});
  Ints(AddNode(g, "Conv", {"data", "w1", "b1"}, "conv1"), "pads", {1, 1, 1, 1});
  for (const char* name : {"scale", "shift", "mean"}) AddTensor(g, name, {8});
  auto* var = g.add_initializer();
  var->set_name("var");
  var->set_data_type(onnx::TensorProto::FLOAT);
  var->add_dims(8);
  for (int i = 0; i < 8; ++i) var->add_float_data(1.0f + 0.1f * i);
  AddNode(g, "BatchNormalization", {"conv1", "scale", "shift", "mean", "var"}, "bn1");
  AddNode(g, "Relu", {"bn1"}, "relu1");
  auto& pool = AddNode(g, "MaxPool", {"relu1"}, "pool1");
  Ints(pool, "kernel_shape", {2, 2});
  Ints(pool, "strides", {2, 2});
  AddTensor(g, "w2", {8, 4, 3, 3});
  auto& conv2 = AddNode(g, "Conv", {"pool1", "w2"}, "conv2");
  auto* group = conv2.add_attribute();
  group->set_name("group");
  group->set_type(onnx::AttributeProto::INT);
  group->set_i(2);
  AddNode(g, "Clip", {"conv2"}, "clip2");
  AddNode(g, "GlobalAveragePool", {"clip2"}, "gap");
  AddNode(g, "Flatten", {"gap"}, "flat");
  AddTensor(g, "wf", {5, 8});
  AddTensor(g, "bf", {5});
  auto& gemm = AddNode(g, "Gemm", {"flat", "wf", "bf"}, "fc");
  auto* trans = gemm.add_attribute();
  trans->set_name("transB");
  trans->set_type(onnx::AttributeProto::INT);
  trans->set_i(1);
  g.add_output()->set_name("fc");
  std::ofstream out(dir / "fuzz.onnx", std::ios::binary);
  model.SerializeToOstream(&out);
}

void Npy(const fs::path& dir) {
  Tensor values({2, 3, 4});
  for (int64_t i = 0; i < values.size(); ++i) values.data()[i] = 0.5f * static_cast<float>(i);
  WriteNpy((dir / "float32_3d.npy").string(), values);
  Tensor truth({6, 5});  // references x queries, a band
  for (int64_t r = 0; r < 6; ++r) {
    for (int64_t q = 0; q < 5; ++q) truth.data()[r * 5 + q] = (r - q == 0 || r - q == 1) ? 1 : 0;
  }
  WriteNpy((dir / "ground_truth.npy").string(), truth);
}

bool Mat(const fs::path& path, enum mat_ft version, bool sparse) {
  mat_t* mat = Mat_CreateVer(path.c_str(), nullptr, version);
  if (mat == nullptr) return false;
  size_t dims[2] = {4, 3};
  matvar_t* var = nullptr;
  std::vector<double> dense = {0, 1, 0, 1, 0, 0, 1, 1, 1, 0, 0, 0};
  std::vector<mat_uint32_t> ir = {1, 3, 0}, jc = {0, 2, 2, 3};
  std::vector<double> data = {1, 1, 1};
  mat_sparse_t s{};
  if (sparse) {
    s.nzmax = s.nir = s.ndata = 3;
    s.ir = ir.data();
    s.jc = jc.data();
    s.njc = 4;
    s.data = data.data();
    var = Mat_VarCreate("GPSMatrix", MAT_C_SPARSE, MAT_T_DOUBLE, 2, dims, &s, MAT_F_DONT_COPY_DATA);
  } else {
    var = Mat_VarCreate("GPSMatrix", MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims, dense.data(), 0);
  }
  const int rc = Mat_VarWrite(mat, var, MAT_COMPRESSION_NONE);
  Mat_VarFree(var);
  Mat_Close(mat);
  return rc == 0;
}

void Database(const fs::path& dir) {
  PlaceDatabase exact(8);
  std::vector<float> rows(96 * 8);
  for (size_t i = 0; i < rows.size(); ++i) rows[i] = static_cast<float>((i * 37) % 11) - 5.0f;
  exact.Add(rows.data(), 96);
  exact.Save((dir / "exact.vprdb").string());
  PlaceDatabase indexed = exact;
  PlaceIndexOptions index;
  index.factory = "IVF2,Flat";
  indexed.BuildIndex(index);
  indexed.Save((dir / "ivf.vprdb").string());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: make_seeds <out> [target...]\n");
    return 2;
  }
  const fs::path out = argv[1];
  for (int i = 2; i < argc; ++i) fs::create_directories(out / argv[i]);
  auto folder = [&](const std::string& target) {
    fs::create_directories(out / target);
    return out / target;
  };
  try {
    Caffemodel(folder("caffemodel"));
    Onnx(folder("onnx"));
    Npy(folder("npy"));
    const fs::path mat = folder("mat");
    if (!Mat(mat / "dense_v5.mat", MAT_FT_MAT5, false) ||
        !Mat(mat / "sparse_v5.mat", MAT_FT_MAT5, true)) {
      std::fprintf(stderr, "make_seeds: matio could not write %s\n", mat.c_str());
      return 1;
    }
    Database(folder("database"));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "make_seeds: %s\n", e.what());
    return 1;
  }
  return 0;
}
