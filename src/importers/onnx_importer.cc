// ONNX model loading: parses the ModelProto with protobuf, checks the opset and the graph input,
// then walks the (topologically sorted) nodes once. Each node is either evaluated at load time
// (onnx_constant_folding.cc) or converted to a layer (onnx_layers.cc, onnx_tensor_layers.cc).

#include "vprfilter/importers/onnx_importer.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl.h>

#include <climits>
#include <filesystem>
#include <fstream>
#include <unordered_set>

#include "importers/onnx_internal.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using onnx_import::ImportContext;

constexpr int64_t kMinOpset = 7;
constexpr int64_t kMaxOpset = 18;

onnx::ModelProto ReadModel(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) throw Error(path + ": cannot open the ONNX model");
  google::protobuf::io::IstreamInputStream raw(&file);
  google::protobuf::io::CodedInputStream coded(&raw);
  // Models with their weights inside can exceed protobuf's historical 64 MiB default.
  coded.SetTotalBytesLimit(INT_MAX);
  onnx::ModelProto model;
  if (!model.ParseFromCodedStream(&coded) || file.bad()) {
    throw Error(path +
                ": not a readable ONNX model (protobuf parsing failed; is the file "
                "corrupt or truncated?)");
  }
  // Arbitrary bytes can parse as a message of unknown fields; a model must have nodes.
  if (!model.has_graph() || model.graph().node_size() == 0) {
    throw Error(path + ": not an ONNX model (no graph with nodes)");
  }
  return model;
}

int64_t DefaultOpset(const onnx::ModelProto& model, const std::string& path) {
  for (const auto& opset : model.opset_import()) {
    if (opset.domain().empty() || opset.domain() == "ai.onnx") {
      if (opset.version() < kMinOpset || opset.version() > kMaxOpset) {
        throw Error(path + ": uses ONNX opset " + std::to_string(opset.version()) +
                    "; only opsets " + std::to_string(kMinOpset) + " to " +
                    std::to_string(kMaxOpset) +
                    " are supported (re-export the model with an "
                    "opset in that range)");
      }
      return opset.version();
    }
  }
  throw Error(path + ": declares no opset for the default ONNX domain");
}

// The image input: the first graph input that is not an initializer (older exporters list the
// weights among the inputs). Further inputs are remembered so that a node reading one fails
// clearly. Only the batch may be symbolic; it becomes 1.
void ReadInput(const onnx::GraphProto& graph, const std::string& path, NetworkDef& def,
               std::unordered_set<std::string>& other_inputs) {
  std::unordered_set<std::string> initializers;
  for (const auto& t : graph.initializer()) initializers.insert(t.name());
  const onnx::ValueInfoProto* input = nullptr;
  for (const auto& value : graph.input()) {
    if (initializers.count(value.name())) continue;
    if (input == nullptr) {
      input = &value;
    } else {
      other_inputs.insert(value.name());
    }
  }
  if (input == nullptr) throw Error(path + ": has no graph input besides its initializers");
  const std::string what = path + ": graph input '" + input->name() + "'";
  if (!input->type().has_tensor_type() ||
      input->type().tensor_type().elem_type() != onnx::TensorProto::FLOAT) {
    throw Error(what + " is not a float tensor");
  }
  const auto& tensor_type = input->type().tensor_type();
  // Images are N x C x H x W; token or feature inputs of other ranks run as a Network.
  const int rank = tensor_type.has_shape() ? tensor_type.shape().dim_size() : 0;
  if (rank < 2 || rank > 12) {
    throw Error(what +
                " must have a shape of 2 to 12 dimensions, the batch first (N x C x H x W "
                "for images)");
  }
  def.input_name = input->name();
  def.input_shape.clear();
  for (int d = 0; d < rank; ++d) {
    const auto& dim = tensor_type.shape().dim(d);
    if (dim.has_dim_value() && dim.dim_value() > 0) {
      def.input_shape.push_back(dim.dim_value());
    } else if (dim.has_dim_value() && d > 0) {
      throw Error(what + " has dimension " + std::to_string(d) + " of size " +
                  std::to_string(dim.dim_value()) + "; every dimension must be positive");
    } else if (d == 0) {
      def.input_shape.push_back(1);
    } else {
      throw Error(what + " has an unknown dimension " + std::to_string(d) +
                  (dim.dim_param().empty() ? "" : " ('" + dim.dim_param() + "')") +
                  "; only the batch dimension may be symbolic");
    }
  }
}

// Folding is tried first, so an op on constants (a Reshape of a weight, an Add of two shapes)
// never becomes a layer; then conversion; anything else is unsupported.
void ImportNode(ImportContext& ctx, const onnx::NodeProto& node,
                const std::unordered_set<std::string>& other_inputs,
                std::unordered_set<std::string>& produced) {
  if (!node.domain().empty() && node.domain() != "ai.onnx") {
    ctx.Fail(node, "is in domain '" + node.domain() + "', which is not supported");
  }
  if (node.output_size() == 0 || node.output(0).empty()) ctx.Fail(node, "has no output");
  // Tensors are looked up by name: a second producer would silently replace the first one for
  // every later reader (and a node writing its own input would make a cycle).
  for (const std::string& output : node.output()) {
    if (output.empty()) continue;  // an omitted optional output
    if (!produced.insert(output).second) {
      ctx.Fail(node, "writes tensor '" + output +
                         "', which an initializer, the graph input or an earlier node already "
                         "produces (tensor names must be unique)");
    }
  }
  bool reads_image = false;
  for (const std::string& input : node.input()) {
    if (input.empty() || ctx.IsConstant(input)) continue;
    if (other_inputs.count(input)) {
      ctx.Fail(node, "reads the graph input '" + input +
                         "', but only single-input networks (input '" + ctx.def->input_name +
                         "') are supported");
    }
    if (!ctx.IsCompute(input)) {
      ctx.Fail(node, "reads '" + input +
                         "', which no earlier node produces (the graph must be topologically "
                         "sorted)");
    }
    reads_image = true;
  }
  if (onnx_import::TryFoldNode(ctx, node) || onnx_import::TryConvertNode(ctx, node)) {
    // Weights are copied into blobs, so a constant nobody reads any more is dropped: peak memory
    // stays near one copy of the weights.
    for (const std::string& input : node.input()) {
      if (--ctx.unread[input] == 0) ctx.constants.erase(input);
    }
    return;
  }
  if (reads_image && (node.op_type() == "ConstantOfShape" || node.op_type() == "Resize" ||
                      node.op_type() == "Range")) {
    ctx.Fail(node,
             "is not supported on tensors computed from the image (it is only evaluated "
             "at load time, on constants and shapes)");
  }
  ctx.Fail(node, "is not supported");
}

}  // namespace

NetworkDef ImportOnnx(const std::string& onnx_path) {
  onnx::ModelProto model = ReadModel(onnx_path);
  onnx::GraphProto& graph = *model.mutable_graph();
  NetworkDef def;
  def.source_format = ModelFormat::kOnnx;
  def.source_files = {onnx_path};
  def.name =
      !graph.name().empty() ? graph.name() : std::filesystem::path(onnx_path).stem().string();

  // Refused before any node is imported: every pass over the nodes would take time in proportion.
  if (graph.node_size() > kMaxLayers) {
    throw Error(onnx_path + ": has " + std::to_string(graph.node_size()) +
                " nodes, more than the limit of " + std::to_string(kMaxLayers));
  }
  ImportContext ctx;
  ctx.path = onnx_path;
  ctx.opset = DefaultOpset(model, onnx_path);
  ctx.def = &def;
  std::unordered_set<std::string> other_inputs;
  ReadInput(graph, onnx_path, def, other_inputs);
  std::unordered_set<std::string> produced = {def.input_name};
  produced.insert(other_inputs.begin(), other_inputs.end());
  for (auto& t : *graph.mutable_initializer()) {
    if (!produced.insert(t.name()).second) {
      throw Error(onnx_path + ": initializer '" + t.name() +
                  "' is declared twice (tensor names must be unique)");
    }
    ctx.constants[t.name()] =
        onnx_import::DecodeTensor(t, onnx_path + ": initializer '" + t.name() + "'");
    onnx::TensorProto().Swap(&t);  // frees the protobuf copy of the data (Clear() would keep it)
  }
  ctx.compute[def.input_name] = onnx_import::ComputeTensor{def.input_name, def.input_shape};
  for (const auto& node : graph.node()) {
    for (const std::string& input : node.input()) ++ctx.readers[input];
  }
  for (const auto& output : graph.output()) ++ctx.readers[output.name()];
  ctx.unread = ctx.readers;

  for (const auto& node : graph.node()) ImportNode(ctx, node, other_inputs, produced);
  for (const auto& output : graph.output()) {
    const auto moved = ctx.batch_moving.find(output.name());
    if (moved != ctx.batch_moving.end()) {
      throw Error(onnx_path + ": graph output '" + output.name() +
                  "' is a Transpose that moves the batch dimension (perm " +
                  ShapeToString(moved->second.perm) + "), which the engine cannot compute");
    }
  }
  if (def.layers.empty()) throw Error(onnx_path + ": has no layers computing on the input image");
  return def;
}

}  // namespace vprfilter
