// Conversion of the ONNX ops of transformers and aggregation heads: MatMul beyond a fully
// connected layer, LayerNormalization, element-wise functions, element-wise binary ops with
// numpy broadcasting, Expand, Transpose and the reductions.

#include <algorithm>
#include <map>
#include <utility>

#include "importers/onnx_internal.h"
#include "vprfilter/core/error.h"

namespace vprfilter::onnx_import {
namespace {

using Node = onnx::NodeProto;

Tensor FloatTensor(ImportContext& ctx, const Node& node, const ConstValue& v, const char* what) {
  if (v.is_int()) ctx.Fail(node, std::string("expects a floating-point ") + what);
  Shape shape = v.shape.empty() ? Shape{1} : v.shape;  // a scalar broadcasts as one value
  return Tensor(std::move(shape), v.floats);
}

LayerDef Layer(LayerType type, LayerParams params) {
  LayerDef layer;
  layer.type = type;
  layer.params = std::move(params);
  return layer;
}

}  // namespace

void ConvertBatchedMatMul(ImportContext& ctx, const Node& node) {
  const ComputeTensor& a = ctx.ComputeInput(node, 0);
  LayerDef layer = Layer(LayerType::kMatMul, MatMulParams{});
  if (ctx.IsCompute(node.input(1))) {
    EmitLayer(ctx, node, std::move(layer), {&a, &ctx.ComputeInput(node, 1)});
    return;
  }
  layer.blobs.push_back(FloatTensor(ctx, node, ctx.ConstInput(node, 1), "right-hand side"));
  EmitLayer(ctx, node, std::move(layer), {&a});
}

bool FoldBiasIntoMatMul(ImportContext& ctx, const Node& node, const ComputeTensor& x,
                        const ConstValue& c) {
  const int index = ctx.def->FindLayer(x.layer);
  // `bias + x` (DINOv2's exports) as well as `x + bias`.
  if (index < 0 || (x.layer != node.input(0) && x.layer != node.input(1)) ||
      ctx.readers[x.layer] != 1 || c.is_int()) {
    return false;
  }
  LayerDef& layer = ctx.def->layers[index];
  if (layer.type != LayerType::kMatMul || layer.inputs.size() != 1) return false;
  auto& p = std::get<MatMulParams>(layer.params);
  if (p.has_bias || NumElements(c.shape) != x.shape.back()) return false;
  for (size_t d = 0; d + 1 < c.shape.size(); ++d) {
    if (c.shape[d] != 1) return false;
  }
  p.has_bias = true;
  layer.blobs.emplace_back(Shape{x.shape.back()}, c.floats);
  layer.name = node.output(0);
  ctx.compute[layer.name] = ComputeTensor{layer.name, x.shape};
  ctx.compute.erase(x.layer);
  return true;
}

void ConvertBinary(ImportContext& ctx, const Node& node) {
  static const std::map<std::string, BinaryOp> ops = {
      {"Add", BinaryOp::kAdd}, {"Sub", BinaryOp::kSub}, {"Mul", BinaryOp::kMul},
      {"Div", BinaryOp::kDiv}, {"Pow", BinaryOp::kPow}, {"Max", BinaryOp::kMax},
      {"Min", BinaryOp::kMin}};
  if (node.input_size() != 2) ctx.Fail(node, "expects two inputs");
  const BinaryOp op = ops.at(node.op_type());
  if (ctx.IsCompute(node.input(0)) && ctx.IsCompute(node.input(1))) {
    EmitLayer(ctx, node, Layer(LayerType::kBinary, BinaryParams{op, false}),
              {&ctx.ComputeInput(node, 0), &ctx.ComputeInput(node, 1)});
    return;
  }
  const int xi = ctx.IsCompute(node.input(0)) ? 0 : 1;
  const ComputeTensor& x = ctx.ComputeInput(node, xi);
  const ConstValue& c = ctx.ConstInput(node, 1 - xi);
  if (op == BinaryOp::kAdd && FoldBiasIntoMatMul(ctx, node, x, c)) return;
  // The constant of a commutative op goes second: the engine then broadcasts it with oneDNN.
  const bool commutative =
      op == BinaryOp::kAdd || op == BinaryOp::kMul || op == BinaryOp::kMax || op == BinaryOp::kMin;
  LayerDef layer = Layer(LayerType::kBinary, BinaryParams{op, xi == 1 && !commutative});
  layer.blobs.push_back(FloatTensor(ctx, node, c, "constant operand"));
  EmitLayer(ctx, node, std::move(layer), {&x});
}

void ConvertUnary(ImportContext& ctx, const Node& node) {
  static const std::map<std::string, UnaryOp> ops = {
      {"Sqrt", UnaryOp::kSqrt}, {"Exp", UnaryOp::kExp}, {"Log", UnaryOp::kLog},
      {"Abs", UnaryOp::kAbs},   {"Neg", UnaryOp::kNeg}, {"Sigmoid", UnaryOp::kSigmoid},
      {"Tanh", UnaryOp::kTanh}, {"Erf", UnaryOp::kErf}, {"Reciprocal", UnaryOp::kReciprocal}};
  EmitLayer(ctx, node, Layer(LayerType::kUnary, UnaryParams{ops.at(node.op_type())}),
            {&ctx.ComputeInput(node, 0)});
}

// LayerNormalization (opset 17): scale and optional bias over the dims from `axis` on.
void ConvertLayerNorm(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  const int64_t rank = static_cast<int64_t>(x.shape.size());
  const int64_t axis = NormalizeAxis(ctx, node, IntAttribute(ctx, node, "axis", -1), rank);
  if (IntAttribute(ctx, node, "stash_type", 1) != 1) {
    ctx.Fail(node, "has stash_type other than 1 (float statistics), which is not supported");
  }
  int64_t normalised = 1;
  for (int64_t d = axis; d < rank; ++d) normalised *= x.shape[d];
  const ConstValue& scale = ctx.ConstInput(node, 1);
  if (scale.is_int() || scale.size() != normalised) {
    ctx.Fail(node, "has a scale of shape " + ShapeToString(scale.shape) + "; expected " +
                       std::to_string(normalised) + " float values (the normalised dims)");
  }
  std::vector<float> bias(static_cast<size_t>(normalised), 0.0f);
  if (HasInput(node, 2)) {
    const ConstValue& b = ctx.ConstInput(node, 2);
    if (b.is_int() || b.size() != normalised) {
      ctx.Fail(node, "has a bias of shape " + ShapeToString(b.shape) + "; expected " +
                         std::to_string(normalised) + " float values");
    }
    bias = b.floats;
  }
  LayerDef layer = Layer(LayerType::kLayerNorm,
                         LayerNormParams{axis, FloatAttribute(ctx, node, "epsilon", 1e-5f)});
  layer.blobs.emplace_back(Shape{normalised}, scale.floats);
  layer.blobs.emplace_back(Shape{normalised}, std::move(bias));
  EmitLayer(ctx, node, std::move(layer), {&x});
}

void ConvertTranspose(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  const int64_t rank = static_cast<int64_t>(x.shape.size());
  std::vector<int64_t> perm;
  for (int64_t d = rank - 1; d >= 0; --d) perm.push_back(d);  // the default reverses the dims
  perm = IntsAttribute(ctx, node, "perm", perm);
  if (static_cast<int64_t>(perm.size()) != rank) {
    ctx.Fail(node, "has a perm of " + std::to_string(perm.size()) + " dims for a rank-" +
                       std::to_string(rank) + " input");
  }
  if (!perm.empty() && perm[0] != 0) {  // resolved by the Gathers reading it (ConvertGather)
    ctx.batch_moving[node.output(0)] = BatchMovingTranspose{x, perm};
    return;
  }
  EmitLayer(ctx, node, Layer(LayerType::kTranspose, TransposeParams{std::move(perm)}), {&x});
}

// ReduceMean/Sum/Max/L2/LogSumExp over `axes` (an attribute; an input from opset 13 for
// ReduceSum and from 18 for the others).
// No axes means every dimension, the batch included, which the engine cannot reduce.
void ConvertReduce(ImportContext& ctx, const Node& node) {
  static const std::map<std::string, ReduceOp> ops = {{"ReduceMean", ReduceOp::kMean},
                                                      {"ReduceSum", ReduceOp::kSum},
                                                      {"ReduceMax", ReduceOp::kMax},
                                                      {"ReduceL2", ReduceOp::kL2},
                                                      {"ReduceLogSumExp", ReduceOp::kLogSumExp}};
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  std::vector<int64_t> axes;
  if ((node.op_type() == "ReduceSum" && ctx.opset >= 13) || ctx.opset >= 18) {
    if (HasInput(node, 1)) {
      const ConstValue& given = ctx.ConstInput(node, 1);
      for (int64_t i = 0; i < given.size(); ++i) axes.push_back(given.AsInt(i));
    }
    if (axes.empty() && IntAttribute(ctx, node, "noop_with_empty_axes", 0) != 0) {
      EmitLayer(ctx, node, Layer(LayerType::kIdentity, {}), {&x});
      return;
    }
  } else {
    axes = IntsAttribute(ctx, node, "axes", {});
  }
  if (axes.empty()) {
    ctx.Fail(node, "reduces every dimension, the batch included, which is not supported");
  }
  const int64_t rank = static_cast<int64_t>(x.shape.size());
  for (int64_t& axis : axes) axis = NormalizeAxis(ctx, node, axis, rank);
  std::sort(axes.begin(), axes.end());
  if (axes.front() == 0) {
    ctx.Fail(node, "reduces over the batch dimension, which is not supported");
  }
  if (std::adjacent_find(axes.begin(), axes.end()) != axes.end()) {
    ctx.Fail(node, "names an axis twice");
  }
  const bool keep_dims = IntAttribute(ctx, node, "keepdims", 1) != 0;
  EmitLayer(
      ctx, node,
      Layer(LayerType::kReduce, ReduceParams{ops.at(node.op_type()), std::move(axes), keep_dims}),
      {&x});
}

// LpNormalization: x / ||x||_p over `axis`, p 1 (sum of |x|) or 2 (ReduceL2), as ONNX defines it
// (no epsilon: a zero vector gives 0 / 0).
void ConvertLpNormalization(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  const int64_t rank = static_cast<int64_t>(x.shape.size());
  const int64_t axis = NormalizeAxis(ctx, node, IntAttribute(ctx, node, "axis", -1), rank);
  const int64_t p = IntAttribute(ctx, node, "p", 2);
  if (p != 1 && p != 2) {
    ctx.Fail(node, "has p " + std::to_string(p) + "; only p 1 and 2 are supported");
  }
  if (axis == 0) ctx.Fail(node, "normalises over the batch dimension, which is not supported");
  const std::string base = node.output(0) + "/lp_";
  const ComputeTensor* magnitude = &x;
  if (p == 1) {
    magnitude = &EmitNamedLayer(ctx, node, base + "abs",
                                Layer(LayerType::kUnary, UnaryParams{UnaryOp::kAbs}), {&x});
  }
  const ComputeTensor& norm =
      EmitNamedLayer(ctx, node, base + "norm",
                     Layer(LayerType::kReduce,
                           ReduceParams{p == 1 ? ReduceOp::kSum : ReduceOp::kL2, {axis}, true}),
                     {magnitude});
  EmitLayer(ctx, node, Layer(LayerType::kBinary, BinaryParams{BinaryOp::kDiv, false}), {&x, &norm});
}

// Expand of a computed tensor (`norm.expand_as(x)` in F.normalize) is its broadcast against zeros
// of the target shape, batch entry 1: x + 0 is x (a -0 becomes +0).
void ConvertExpand(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  const ConstValue& target = ctx.ConstInput(node, 1);
  if (!target.is_int() || target.shape.size() != 1) {
    ctx.Fail(node, "expects a 1-D integer target shape, got " + ShapeToString(target.shape));
  }
  Shape zeros = target.ints;
  if (zeros.size() > x.shape.size()) {
    ctx.Fail(node, "expands " + ShapeToString(x.shape) + " to more dimensions (" +
                       ShapeToString(zeros) + "), which is not supported");
  }
  if (zeros.size() == x.shape.size() && !zeros.empty()) zeros[0] = 1;  // the batch broadcasts
  const int64_t count = CheckedNumElements(zeros, ctx.path + ": " + ImportContext::Describe(node));
  LayerDef layer = Layer(LayerType::kBinary, BinaryParams{BinaryOp::kAdd, false});
  layer.blobs.emplace_back(
      zeros.empty() ? Shape{1} : zeros,
      std::vector<float>(static_cast<size_t>(std::max<int64_t>(count, 1)), 0.0f));
  EmitLayer(ctx, node, std::move(layer), {&x});
}

}  // namespace vprfilter::onnx_import
