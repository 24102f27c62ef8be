// Conversion of ONNX ops that combine or reshape image tensors: fully connected (Gemm, MatMul),
// element-wise arithmetic, Sum, Flatten, Reshape, Concat, Squeeze and Unsqueeze. The
// transformer forms of MatMul and arithmetic are in onnx_transformer_layers.cc.

#include <utility>

#include "importers/onnx_internal.h"
#include "vprfilter/core/error.h"

namespace vprfilter::onnx_import {
namespace {

using Node = onnx::NodeProto;

const ConstValue& FloatWeights(ImportContext& ctx, const Node& node, int index, size_t rank) {
  if (ctx.IsCompute(node.input(index))) {
    ctx.Fail(node,
             "multiplies two tensors computed from the image; only a constant right-hand "
             "side (a fully connected layer) is supported");
  }
  const ConstValue& v = ctx.ConstInput(node, index);
  if (v.is_int()) ctx.Fail(node, "expects floating-point input " + std::to_string(index));
  if (v.shape.size() != rank) {
    ctx.Fail(node, "expects a rank-" + std::to_string(rank) + " input " + std::to_string(index) +
                       ", got " + ShapeToString(v.shape));
  }
  return v;
}

// kInnerProduct flattens its input from axis 1, so the per-image size must match the weights.
void CheckInnerProductInput(ImportContext& ctx, const Node& node, const ComputeTensor& x,
                            int64_t inputs) {
  const int64_t per_image = NumElements(x.shape) / std::max<int64_t>(x.shape[0], 1);
  if (x.shape.size() < 2 || per_image != inputs) {
    ctx.Fail(node, "has weights for " + std::to_string(inputs) + " inputs, but its input is " +
                       ShapeToString(x.shape));
  }
}

LayerDef InnerProduct(std::vector<float> weights, int64_t outputs, int64_t inputs) {
  LayerDef layer;
  layer.type = LayerType::kInnerProduct;
  layer.params = InnerProductParams{outputs, false};
  layer.blobs.emplace_back(Shape{outputs, inputs}, std::move(weights));
  return layer;
}

// The constant operand of an element-wise op as one value per channel (axis 1), or a failure
// when it varies along any other axis of the image tensor (numpy broadcasting aligns trailing
// dimensions, so (C, 1, 1) and (1, C, 1, 1) are per-channel for NCHW, (C) is for N x C).
std::vector<float> PerChannel(ImportContext& ctx, const Node& node, const ConstValue& c,
                              const Shape& x) {
  if (c.is_int()) ctx.Fail(node, "expects a floating-point constant operand");
  if (x.size() < 2) ctx.Fail(node, "expects an image tensor with a channel dimension");
  const int64_t channels = x[1];
  const size_t offset = x.size() - std::min(x.size(), c.shape.size());
  bool per_channel = c.shape.size() <= x.size();
  int64_t constant_channels = 1;
  for (size_t d = 0; per_channel && d < c.shape.size(); ++d) {
    const size_t axis = offset + d;
    if (axis == 1 && (c.shape[d] == channels || c.shape[d] == 1)) {
      constant_channels = c.shape[d];
    } else if (c.shape[d] != 1) {
      per_channel = false;
    }
  }
  if (!per_channel) {
    ctx.Fail(node, "combines an image tensor of shape " + ShapeToString(x) +
                       " with a constant of shape " + ShapeToString(c.shape) +
                       "; only scalar or per-channel constants ((C,1,1) or (1,C,1,1)) are "
                       "supported");
  }
  if (constant_channels == 1) return std::vector<float>(channels, c.floats.at(0));
  return c.floats;
}

// Whether PerChannel applies: a float constant that varies at most along axis 1.
bool IsPerChannel(const ConstValue& c, const Shape& x) {
  if (c.is_int() || x.size() < 2 || c.shape.size() > x.size()) return false;
  const size_t offset = x.size() - c.shape.size();
  for (size_t d = 0; d < c.shape.size(); ++d) {
    const bool channel_axis = offset + d == 1 && c.shape[d] == x[1];
    if (!channel_axis && c.shape[d] != 1) return false;
  }
  return true;
}

// A constant bias added right after a fully connected layer becomes that layer's bias; the layer
// takes the Add's output name, so it stays addressable by the tensor name the model uses. Only
// done when the Add is the single reader, so no other layer sees the change.
bool FoldBiasIntoInnerProduct(ImportContext& ctx, const Node& node, const ComputeTensor& x,
                              const std::string& tensor, const std::vector<float>& bias) {
  const int index = ctx.def->FindLayer(x.layer);
  if (index < 0 || x.layer != tensor || ctx.readers[tensor] != 1) return false;
  LayerDef& layer = ctx.def->layers[index];
  if (layer.type != LayerType::kInnerProduct) return false;
  if (layer.blobs.size() == 1) layer.blobs.emplace_back(Shape{x.shape[1]}, 0.0f);
  std::get<InnerProductParams>(layer.params).has_bias = true;
  for (size_t o = 0; o < bias.size(); ++o) layer.blobs[1].values()[o] += bias[o];
  layer.name = node.output(0);
  ctx.compute[layer.name] = ComputeTensor{layer.name, x.shape};
  ctx.compute.erase(tensor);
  return true;
}

}  // namespace

void ConvertGemm(ImportContext& ctx, const onnx::NodeProto& node) {
  const ComputeTensor& a = ctx.ComputeInput(node, 0);
  if (IntAttribute(ctx, node, "transA", 0) != 0) {
    ctx.Fail(node, "has transA 1 (transposed activations), which is not supported");
  }
  const ConstValue& b = FloatWeights(ctx, node, 1, 2);
  const bool trans_b = IntAttribute(ctx, node, "transB", 0) != 0;
  const float alpha = FloatAttribute(ctx, node, "alpha", 1.0f);
  const float beta = FloatAttribute(ctx, node, "beta", 1.0f);
  // kInnerProduct wants (outputs, inputs); B is that with transB = 1 and its transpose otherwise.
  const int64_t outputs = trans_b ? b.shape[0] : b.shape[1];
  const int64_t inputs = trans_b ? b.shape[1] : b.shape[0];
  CheckInnerProductInput(ctx, node, a, inputs);
  std::vector<float> weights(static_cast<size_t>(outputs * inputs));
  for (int64_t o = 0; o < outputs; ++o) {
    for (int64_t i = 0; i < inputs; ++i) {
      weights[o * inputs + i] =
          alpha * (trans_b ? b.floats[o * inputs + i] : b.floats[i * outputs + o]);
    }
  }
  LayerDef layer = InnerProduct(std::move(weights), outputs, inputs);
  if (HasInput(node, 2)) {
    const ConstValue& c = ctx.ConstInput(node, 2);
    if (c.is_int() || (c.size() != outputs && c.size() != 1)) {
      ctx.Fail(node, "has a bias C of shape " + ShapeToString(c.shape) + "; expected " +
                         std::to_string(outputs) + " float values (one per output) or a scalar");
    }
    std::vector<float> bias(static_cast<size_t>(outputs));
    for (int64_t o = 0; o < outputs; ++o) bias[o] = beta * c.floats[c.size() == 1 ? 0 : o];
    layer.blobs.emplace_back(Shape{outputs}, std::move(bias));
    std::get<InnerProductParams>(layer.params).has_bias = true;
  }
  EmitLayer(ctx, node, std::move(layer), {&a});
}

// MatMul with a constant (inputs x outputs) right-hand side is a fully connected layer without
// bias; a following Add of a constant vector becomes its bias (see ConvertElementwise).
void ConvertMatMul(ImportContext& ctx, const onnx::NodeProto& node) {
  const ComputeTensor& a = ctx.ComputeInput(node, 0);
  // Token sequences (N x T x K), batched weights and products of two computed tensors
  // (attention) are the engine's kMatMul; an N x K input with a 2-D constant stays a fully
  // connected layer, which the CNN path (bias folding, filtering) knows.
  if (a.shape.size() != 2 || ctx.IsCompute(node.input(1)) ||
      ctx.ConstInput(node, 1).shape.size() != 2) {
    ConvertBatchedMatMul(ctx, node);
    return;
  }
  const ConstValue& b = FloatWeights(ctx, node, 1, 2);
  const int64_t inputs = b.shape[0], outputs = b.shape[1];
  CheckInnerProductInput(ctx, node, a, inputs);
  std::vector<float> weights(static_cast<size_t>(outputs * inputs));
  for (int64_t o = 0; o < outputs; ++o) {
    for (int64_t i = 0; i < inputs; ++i) weights[o * inputs + i] = b.floats[i * outputs + o];
  }
  EmitLayer(ctx, node, InnerProduct(std::move(weights), outputs, inputs), {&a});
}

// Add/Sub/Mul/Div with one image tensor and one per-channel constant -> kChannelAffine (what
// batch norm folding and filtering know); Add of two tensors of one shape -> kAdd; everything
// else (broadcasting, a constant divided by a tensor, products of two tensors) -> kBinary.
void ConvertElementwise(ImportContext& ctx, const onnx::NodeProto& node) {
  const std::string& op = node.op_type();
  if (node.input_size() != 2) ctx.Fail(node, "expects two inputs");
  if (ctx.IsCompute(node.input(0)) && ctx.IsCompute(node.input(1))) {
    const ComputeTensor& a = ctx.ComputeInput(node, 0);
    const ComputeTensor& b = ctx.ComputeInput(node, 1);
    if (op != "Add" || a.shape != b.shape) {
      ConvertBinary(ctx, node);
      return;
    }
    LayerDef layer;
    layer.type = LayerType::kAdd;
    EmitLayer(ctx, node, std::move(layer), {&a, &b});
    return;
  }
  const int xi = ctx.IsCompute(node.input(0)) ? 0 : 1;
  const ComputeTensor& x = ctx.ComputeInput(node, xi);
  const ConstValue& constant = ctx.ConstInput(node, 1 - xi);
  if (!IsPerChannel(constant, x.shape) || (op == "Div" && xi != 0)) {
    ConvertBinary(ctx, node);
    return;
  }
  const std::vector<float> c = PerChannel(ctx, node, constant, x.shape);
  if (op == "Add" && FoldBiasIntoInnerProduct(ctx, node, x, node.input(xi), c)) return;
  const int64_t channels = x.shape[1];
  std::vector<float> scale(channels, 1.0f), shift(channels, 0.0f);
  for (int64_t k = 0; k < channels; ++k) {
    if (op == "Add") {
      shift[k] = c[k];
    } else if (op == "Sub") {
      // x - c, or c - x when the constant comes first.
      scale[k] = xi == 0 ? 1.0f : -1.0f;
      shift[k] = xi == 0 ? -c[k] : c[k];
    } else if (op == "Mul") {
      scale[k] = c[k];
    } else {  // Div
      if (xi != 0) ctx.Fail(node, "divides a constant by an image tensor, which is not supported");
      if (c[k] == 0.0f) ctx.Fail(node, "divides by zero");
      scale[k] = 1.0f / c[k];
    }
  }
  LayerDef layer;
  layer.type = LayerType::kChannelAffine;
  layer.blobs.emplace_back(Shape{channels}, std::move(scale));
  layer.blobs.emplace_back(Shape{channels}, std::move(shift));
  EmitLayer(ctx, node, std::move(layer), {&x});
}

void ConvertSum(ImportContext& ctx, const onnx::NodeProto& node) {
  std::vector<const ComputeTensor*> inputs;
  for (int i = 0; i < node.input_size(); ++i) inputs.push_back(&ctx.ComputeInput(node, i));
  if (inputs.empty()) ctx.Fail(node, "has no inputs");
  LayerDef layer;
  layer.type = LayerType::kAdd;
  EmitLayer(ctx, node, std::move(layer), inputs);
}

void ConvertFlatten(ImportContext& ctx, const onnx::NodeProto& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  int64_t axis = IntAttribute(ctx, node, "axis", 1);
  const int64_t rank = static_cast<int64_t>(x.shape.size());
  if (axis < 0) axis += rank;
  // ONNX's output is (d0 * ... * d(axis-1), rest), 2-D; kFlatten keeps the dimensions before its
  // axis (Caffe). They agree at axis 1, and at a larger axis when d1 ... d(axis-1) are all 1.
  for (int64_t d = 1; d < axis && d < rank; ++d) {
    if (x.shape[d] != 1) {
      ctx.Fail(node, "has axis " + std::to_string(axis) + " on an input of shape " +
                         ShapeToString(x.shape) +
                         ", which merges the batch dimension with the next ones; only axis 1 "
                         "(N x rest) is supported");
    }
  }
  if (axis > 1 && axis <= rank) axis = 1;  // out of range stays, for the shape check's message
  LayerDef layer;
  layer.type = LayerType::kFlatten;
  layer.params = FlattenParams{axis};
  EmitLayer(ctx, node, std::move(layer), {&x});
}

void ConvertReshape(ImportContext& ctx, const onnx::NodeProto& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  if (IntAttribute(ctx, node, "allowzero", 0) != 0) {  // opset 14
    ctx.Fail(node, "has allowzero 1 (0 as an empty dimension), which is not supported");
  }
  const ConstValue& shape = ctx.ConstInput(node, 1);
  if (!shape.is_int() || shape.shape.size() != 1) {
    ctx.Fail(node, "expects a 1-D integer target shape, got " + ShapeToString(shape.shape));
  }
  LayerDef layer;
  layer.type = LayerType::kReshape;
  layer.params = ReshapeParams{shape.ints};
  EmitLayer(ctx, node, std::move(layer), {&x});
}

void ConvertConcat(ImportContext& ctx, const onnx::NodeProto& node) {
  if (FindAttribute(node, "axis") == nullptr) ctx.Fail(node, "lacks the required attribute 'axis'");
  std::vector<const ComputeTensor*> inputs;
  for (int i = 0; i < node.input_size(); ++i) {
    // A constant (a class token expanded to the export's batch of 1) becomes a layer of its own
    // that the engine repeats over the batch.
    if (ctx.IsConstant(node.input(i)) && !ctx.IsCompute(node.input(i))) {
      const ConstValue& c = ctx.ConstInput(node, i);
      if (c.is_int() || c.shape.size() < 2 || c.shape[0] != 1) {
        ctx.Fail(node, "concatenates the constant '" + node.input(i) + "' of shape " +
                           ShapeToString(c.shape) +
                           " with computed tensors; only a float constant with a batch "
                           "dimension of 1 (repeated over the batch) is supported");
      }
      EmitConstantLayer(ctx, node.input(i), c);
    }
    inputs.push_back(&ctx.ComputeInput(node, i));
  }
  LayerDef layer;
  layer.type = LayerType::kConcat;
  layer.params = ConcatParams{IntAttribute(ctx, node, "axis", 1)};
  EmitLayer(ctx, node, std::move(layer), inputs);
}

// Squeeze/Unsqueeze of an image tensor is a reshape to the computed shape, as long as the batch
// dimension stays where it is.
void ConvertSqueeze(ImportContext& ctx, const onnx::NodeProto& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  const bool squeeze = node.op_type() == "Squeeze";
  Shape shape = squeeze ? SqueezeShape(ctx, node, x.shape) : UnsqueezeShape(ctx, node, x.shape);
  const std::vector<int64_t> axes = SqueezeAxes(ctx, node);
  const int64_t rank = static_cast<int64_t>(squeeze ? x.shape.size() : shape.size());
  bool touches_batch = squeeze && axes.empty() && x.shape[0] == 1;
  for (int64_t axis : axes) touches_batch |= NormalizeAxis(ctx, node, axis, rank) == 0;
  if (touches_batch) {
    ctx.Fail(node, "would remove or insert the batch dimension, which is not supported");
  }
  shape[0] = 0;  // copy the batch, so the layer works at any batch size
  LayerDef layer;
  layer.type = LayerType::kReshape;
  layer.params = ReshapeParams{std::move(shape)};
  EmitLayer(ctx, node, std::move(layer), {&x});
}

}  // namespace vprfilter::onnx_import
