#pragma once

// Private to the ONNX importer (src/importers/onnx_*.cc): the state shared by the loader, the
// load-time evaluator of constant/shape subgraphs and the converter of compute ops to LayerDefs.

#include <onnx/onnx_pb.h>

#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter::onnx_import {

// A tensor whose value is known at load time (initializer, Constant node or folded subgraph).
// Integer and boolean ONNX types are kept as int64, floating-point types as float: shape
// arithmetic needs exact int64, weights need float, and nothing here needs more distinctions.
struct ConstValue {
  enum class Kind { kFloat, kInt64 };
  Kind kind = Kind::kFloat;
  Shape shape;
  std::vector<float> floats;  // used when kind == kFloat
  std::vector<int64_t> ints;  // used when kind == kInt64

  int64_t size() const { return NumElements(shape); }
  bool is_int() const { return kind == Kind::kInt64; }
  // Element i converted to double / int64 whatever the kind.
  double AsDouble(int64_t i) const;
  int64_t AsInt(int64_t i) const;
};

ConstValue MakeInts(Shape shape, std::vector<int64_t> values);
ConstValue MakeFloats(Shape shape, std::vector<float> values);

// A tensor computed from the image: which emitted layer (or the network input) produces it and
// its shape, batch included, at the model's declared input shape.
struct ComputeTensor {
  std::string layer;
  Shape shape;
};

// A Transpose that moves the batch dimension, not emitted: only a Gather on its new first axis
// with a constant scalar index may read it (DINOv2's qkv split, `qkv.permute(2, 0, 3, 1, 4)` and
// `q, k, v = qkv[0], qkv[1], qkv[2]`), which becomes a slice of the source and a transpose that
// keeps the batch first.
struct BatchMovingTranspose {
  ComputeTensor source;
  std::vector<int64_t> perm;
};

struct ImportContext {
  std::string path;   // for messages
  int64_t opset = 0;  // of the default domain
  NetworkDef* def = nullptr;
  std::unordered_map<std::string, ConstValue> constants;
  std::unordered_map<std::string, ComputeTensor> compute;
  std::unordered_map<std::string, BatchMovingTranspose> batch_moving;
  // How many node inputs and graph outputs read each tensor; an emitted layer is only changed
  // after the fact (a bias folded in) when its output has exactly one reader.
  std::unordered_map<std::string, int> readers;
  // The readers not imported yet; a constant is freed when its count reaches zero.
  std::unordered_map<std::string, int> unread;

  // "node 'name' (op 'Type')", using the first output when the node has no name.
  static std::string Describe(const onnx::NodeProto& node);
  // Throws Error "<path>: node 'name' (op 'Type') <what>".
  [[noreturn]] void Fail(const onnx::NodeProto& node, const std::string& what) const;

  bool IsConstant(const std::string& tensor) const { return constants.count(tensor) > 0; }
  bool IsCompute(const std::string& tensor) const {
    return compute.count(tensor) > 0 || batch_moving.count(tensor) > 0;
  }
  // Input `index` of `node` as a known value; fails naming the node when it is not known.
  const ConstValue& ConstInput(const onnx::NodeProto& node, int index) const;
  // Input `index` of `node` as an image tensor; fails naming the node when it is not one.
  const ComputeTensor& ComputeInput(const onnx::NodeProto& node, int index) const;
};

// True when input `index` exists and is not the empty name ONNX uses for an omitted input.
bool HasInput(const onnx::NodeProto& node, int index);

// Attribute access. Missing attributes give the default; an attribute of the wrong type fails.
const onnx::AttributeProto* FindAttribute(const onnx::NodeProto& node, const std::string& name);
int64_t IntAttribute(const ImportContext& ctx, const onnx::NodeProto& node, const std::string& name,
                     int64_t fallback);
float FloatAttribute(const ImportContext& ctx, const onnx::NodeProto& node, const std::string& name,
                     float fallback);
std::string StringAttribute(const ImportContext& ctx, const onnx::NodeProto& node,
                            const std::string& name, const std::string& fallback);
std::vector<int64_t> IntsAttribute(const ImportContext& ctx, const onnx::NodeProto& node,
                                   const std::string& name, const std::vector<int64_t>& fallback);

// Decodes an initializer or Constant value. `what` names the tensor in messages.
ConstValue DecodeTensor(const onnx::TensorProto& tensor, const std::string& what);

// Load-time evaluation (onnx_constant_folding.cc). Returns false when the op is not one that can
// be evaluated or an input is not known; on success the node's outputs are in ctx.constants.
bool TryFoldNode(ImportContext& ctx, const onnx::NodeProto& node);
// Resize of a constant (onnx_resize.cc): position embeddings interpolated to the input's grid.
ConstValue FoldResize(ImportContext& ctx, const onnx::NodeProto& node);

// Conversion of an op computing on image tensors (onnx_layers.cc). Returns false when the op is
// not supported; on success the layer(s) are appended to ctx.def and the outputs are in
// ctx.compute.
bool TryConvertNode(ImportContext& ctx, const onnx::NodeProto& node);

// Appends `layer` (type, params and blobs filled in) for `node`: names it after the node's first
// output, sets source_type and the input layer names, infers its output shape and records the
// output in ctx.compute. Fails when a further output of the node (BatchNorm statistics, Dropout
// mask, MaxPool indices) is read, since only the first output is computed.
void EmitLayer(ImportContext& ctx, const onnx::NodeProto& node, LayerDef layer,
               const std::vector<const ComputeTensor*>& inputs);
// As EmitLayer for a layer named `name` (a further output of `node`, or a step of its
// conversion), with no check of the node's other outputs. Returns the new tensor.
const ComputeTensor& EmitNamedLayer(ImportContext& ctx, const onnx::NodeProto& node,
                                    const std::string& name, LayerDef layer,
                                    const std::vector<const ComputeTensor*>& inputs);

// A kConstant layer named `name` holding the float constant `value` (first dim 1), which the
// engine repeats over the batch; `name` then reads as a computed tensor too.
void EmitConstantLayer(ImportContext& ctx, const std::string& name, const ConstValue& value);

// Gather's index `index` into a dim of size `dim`, negative ones counted from the end; fails
// naming the node when out of range. Shared by folding and conversion.
int64_t GatherIndex(const ImportContext& ctx, const onnx::NodeProto& node, int64_t index,
                    int64_t dim);

// Slice's window on a tensor of `shape` (starts/ends/axes/steps from attributes before opset 10,
// inputs from 10 on), ONNX's negative indices and clamping resolved: per dim the first index,
// the step and the output size (0 when empty). Shared by folding and conversion.
struct SliceWindow {
  Shape begin, step, shape;
  // False when the batch dim (0) is named with anything but [0, end) in steps of 1, the end at
  // least INT32_MAX (what exporters write for "to the end"): a batch-1 export cannot tell a
  // slice of the batch from the whole batch otherwise.
  bool whole_batch = true;
};
SliceWindow ResolveSlice(const ImportContext& ctx, const onnx::NodeProto& node, const Shape& shape);

// Converters of ops that reshape or combine tensors (onnx_tensor_layers.cc); the others live in
// onnx_layers.cc, which dispatches to all of them.
void ConvertGemm(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertMatMul(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertElementwise(ImportContext& ctx, const onnx::NodeProto& node);  // Add Sub Mul Div
void ConvertSum(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertFlatten(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertReshape(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertConcat(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertSqueeze(ImportContext& ctx, const onnx::NodeProto& node);  // and Unsqueeze
// The transformer and head ops (onnx_transformer_layers.cc).
void ConvertBatchedMatMul(ImportContext& ctx, const onnx::NodeProto& node);  // kMatMul
void ConvertBinary(ImportContext& ctx, const onnx::NodeProto& node);  // Add Sub Mul Div Pow Max Min
void ConvertUnary(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertLayerNorm(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertTranspose(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertReduce(ImportContext& ctx, const onnx::NodeProto& node);  // ReduceMean, ReduceSum, ...
void ConvertExpand(ImportContext& ctx, const onnx::NodeProto& node);
// Slices of computed tensors (onnx_slice_layers.cc).
void ConvertSlice(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertGather(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertSplit(ImportContext& ctx, const onnx::NodeProto& node);
// LpNormalization as a reduction and a division (onnx_transformer_layers.cc).
void ConvertLpNormalization(ImportContext& ctx, const onnx::NodeProto& node);
// Einsum of two operands that is a (batched) matrix product (onnx_einsum.cc).
void ConvertEinsum(ImportContext& ctx, const onnx::NodeProto& node);
// Tile and Range (onnx_tile_range.cc): folded on constants; Tile of a computed tensor converted.
ConstValue FoldTile(ImportContext& ctx, const onnx::NodeProto& node);
ConstValue FoldRange(ImportContext& ctx, const onnx::NodeProto& node);
void ConvertTile(ImportContext& ctx, const onnx::NodeProto& node);

// Squeeze/Unsqueeze axes: an attribute before opset 13, the optional input 1 from 13 on.
std::vector<int64_t> SqueezeAxes(const ImportContext& ctx, const onnx::NodeProto& node);
// Shared by folding and conversion: output shape of Squeeze/Unsqueeze given the input shape.
Shape SqueezeShape(const ImportContext& ctx, const onnx::NodeProto& node, const Shape& in);
Shape UnsqueezeShape(const ImportContext& ctx, const onnx::NodeProto& node, const Shape& in);

// Normalizes a possibly negative axis against `rank`, failing naming the node if out of range.
int64_t NormalizeAxis(const ImportContext& ctx, const onnx::NodeProto& node, int64_t axis,
                      int64_t rank);

}  // namespace vprfilter::onnx_import
