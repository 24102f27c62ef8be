// Conversion of ONNX ops computing on image tensors into LayerDefs: convolution, pooling,
// activations, normalization, padding and softmax, plus the dispatch over all converters.

#include <cmath>
#include <limits>
#include <map>
#include <utility>

#include "importers/onnx_internal.h"
#include "vprfilter/core/error.h"

namespace vprfilter::onnx_import {
namespace {

using Node = onnx::NodeProto;
using Converter = void (*)(ImportContext&, const Node&);

LayerDef Layer(LayerType type, LayerParams params = {}) {
  LayerDef layer;
  layer.type = type;
  layer.params = std::move(params);
  return layer;
}

const ComputeTensor& Image4D(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  if (x.shape.size() != 4) {
    ctx.Fail(node, "expects a 4-D input (N x C x H x W), got " + ShapeToString(x.shape));
  }
  return x;
}

std::vector<int64_t> Pair(ImportContext& ctx, const Node& node, const std::string& name,
                          int64_t fallback) {
  const std::vector<int64_t> v = IntsAttribute(ctx, node, name, {fallback, fallback});
  if (v.size() != 2) {
    ctx.Fail(node, "has '" + name + "' with " + std::to_string(v.size()) +
                       " values; only 2-D (H, W) operations are supported");
  }
  for (int64_t x : v) {
    if (x <= 0) ctx.Fail(node, "has a non-positive value in '" + name + "'");
  }
  return v;
}

// Sliding-window geometry shared by Conv and the pooling ops.
struct Window {
  int64_t stride_h = 1, stride_w = 1, dilation_h = 1, dilation_w = 1;
  int64_t top = 0, left = 0, bottom = 0, right = 0;
};

// Reads strides, dilations and pads, resolving auto_pad against the input size. ONNX writes pads
// as [x1_begin, x2_begin, x1_end, x2_end], i.e. [top, left, bottom, right] for NCHW.
Window ReadWindow(ImportContext& ctx, const Node& node, const Shape& in, int64_t kernel_h,
                  int64_t kernel_w) {
  Window w;
  const auto strides = Pair(ctx, node, "strides", 1);
  const auto dilations = Pair(ctx, node, "dilations", 1);
  w.stride_h = strides[0];
  w.stride_w = strides[1];
  w.dilation_h = dilations[0];
  w.dilation_w = dilations[1];
  const std::vector<int64_t> pads = IntsAttribute(ctx, node, "pads", {0, 0, 0, 0});
  if (pads.size() != 4)
    ctx.Fail(node, "has 'pads' with " + std::to_string(pads.size()) +
                       " values; expected 4 (top, left, bottom, right)");
  for (int64_t p : pads) {
    if (p < 0) ctx.Fail(node, "has negative 'pads'");
  }
  const std::string auto_pad = StringAttribute(ctx, node, "auto_pad", "NOTSET");
  const bool explicit_pads = pads != std::vector<int64_t>{0, 0, 0, 0};
  if (auto_pad == "NOTSET") {
    w.top = pads[0];
    w.left = pads[1];
    w.bottom = pads[2];
    w.right = pads[3];
  } else if (explicit_pads) {
    ctx.Fail(node, "has both auto_pad '" + auto_pad + "' and explicit pads");
  } else if (auto_pad == "SAME_UPPER" || auto_pad == "SAME_LOWER") {
    // Output = ceil(input / stride); the odd pixel of padding goes to the end for SAME_UPPER
    // and to the beginning for SAME_LOWER.
    auto same = [&](int64_t size, int64_t kernel, int64_t stride, int64_t dilation, int64_t& begin,
                    int64_t& end) {
      const int64_t out = (size + stride - 1) / stride;
      const int64_t total =
          std::max<int64_t>(0, (out - 1) * stride + (kernel - 1) * dilation + 1 - size);
      const int64_t half = total / 2;
      begin = auto_pad == "SAME_UPPER" ? half : total - half;
      end = total - begin;
    };
    same(in[2], kernel_h, w.stride_h, w.dilation_h, w.top, w.bottom);
    same(in[3], kernel_w, w.stride_w, w.dilation_w, w.left, w.right);
  } else if (auto_pad != "VALID") {
    ctx.Fail(node,
             "has auto_pad '" + auto_pad + "'; expected NOTSET, VALID, SAME_UPPER or SAME_LOWER");
  }
  return w;
}

const ConstValue& FloatConst(ImportContext& ctx, const Node& node, int index) {
  const ConstValue& v = ctx.ConstInput(node, index);
  if (v.is_int()) ctx.Fail(node, "expects floating-point input " + std::to_string(index));
  return v;
}

void ConvertConv(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = Image4D(ctx, node);
  const ConstValue& weights = FloatConst(ctx, node, 1);
  if (weights.shape.size() != 4) {
    ctx.Fail(node, "has weights of shape " + ShapeToString(weights.shape) +
                       "; only 2-D convolution (O x I/group x KH x KW) is supported");
  }
  ConvolutionParams p;
  p.out_channels = weights.shape[0];
  p.kernel_h = weights.shape[2];
  p.kernel_w = weights.shape[3];
  const auto kernel = IntsAttribute(ctx, node, "kernel_shape", {p.kernel_h, p.kernel_w});
  if (kernel != std::vector<int64_t>{p.kernel_h, p.kernel_w}) {
    ctx.Fail(node,
             "has kernel_shape that disagrees with its weights " + ShapeToString(weights.shape));
  }
  p.groups = IntAttribute(ctx, node, "group", 1);
  if (p.groups <= 0 || weights.shape[1] * p.groups != x.shape[1]) {
    ctx.Fail(node, "has weights for " + std::to_string(weights.shape[1]) +
                       " input channels per group with group " + std::to_string(p.groups) +
                       ", but its input has " + std::to_string(x.shape[1]) + " channels");
  }
  const Window w = ReadWindow(ctx, node, x.shape, p.kernel_h, p.kernel_w);
  p.stride_h = w.stride_h;
  p.stride_w = w.stride_w;
  p.dilation_h = w.dilation_h;
  p.dilation_w = w.dilation_w;
  p.pad_top = w.top;
  p.pad_left = w.left;
  p.pad_bottom = w.bottom;
  p.pad_right = w.right;
  LayerDef layer = Layer(LayerType::kConvolution);
  layer.blobs.emplace_back(weights.shape, weights.floats);
  p.has_bias = HasInput(node, 2);
  if (p.has_bias) {
    const ConstValue& bias = FloatConst(ctx, node, 2);
    if (bias.size() != p.out_channels) {
      ctx.Fail(node, "has a bias of " + std::to_string(bias.size()) + " values for " +
                         std::to_string(p.out_channels) + " output channels");
    }
    layer.blobs.emplace_back(Shape{p.out_channels}, bias.floats);
  }
  layer.params = p;
  EmitLayer(ctx, node, std::move(layer), {&x});
}

void ConvertPool(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = Image4D(ctx, node);
  PoolingParams p;
  p.method = node.op_type() == "MaxPool" ? PoolMethod::kMax : PoolMethod::kAverage;
  const auto* kernel_attr = FindAttribute(node, "kernel_shape");
  if (kernel_attr == nullptr) ctx.Fail(node, "lacks the required attribute 'kernel_shape'");
  const auto kernel = Pair(ctx, node, "kernel_shape", 1);
  p.kernel_h = kernel[0];
  p.kernel_w = kernel[1];
  if (IntAttribute(ctx, node, "storage_order", 0) != 0) {
    ctx.Fail(node, "has storage_order 1 (column-major indices), which is not supported");
  }
  const Window w = ReadWindow(ctx, node, x.shape, p.kernel_h, p.kernel_w);
  if (w.dilation_h != 1 || w.dilation_w != 1) {
    ctx.Fail(node, "has dilations, which are not supported for pooling");
  }
  p.stride_h = w.stride_h;
  p.stride_w = w.stride_w;
  p.pad_top = w.top;
  p.pad_left = w.left;
  p.pad_bottom = w.bottom;
  p.pad_right = w.right;
  p.ceil_mode = IntAttribute(ctx, node, "ceil_mode", 0) != 0;
  // count_include_pad counts the explicit pads but not the extra ceil_mode border (as in PyTorch
  // and onnxruntime), which is Caffe's divisor.
  p.divisor = IntAttribute(ctx, node, "count_include_pad", 0) != 0
                  ? PoolingParams::AverageDivisor::kCaffe
                  : PoolingParams::AverageDivisor::kExcludePadding;
  EmitLayer(ctx, node, Layer(LayerType::kPooling, p), {&x});
}

void ConvertGlobalPool(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = Image4D(ctx, node);
  PoolingParams p;
  p.method = node.op_type() == "GlobalMaxPool" ? PoolMethod::kMax : PoolMethod::kAverage;
  p.global = true;
  EmitLayer(ctx, node, Layer(LayerType::kPooling, p), {&x});
}

void ConvertRelu(ImportContext& ctx, const Node& node) {
  ReLUParams p;
  if (node.op_type() == "LeakyRelu") p.negative_slope = FloatAttribute(ctx, node, "alpha", 0.01f);
  EmitLayer(ctx, node, Layer(LayerType::kReLU, p), {&ctx.ComputeInput(node, 0)});
}

// Before opset 11 the bounds are attributes; from 11 on they are optional scalar inputs.
// A missing bound is unbounded.
void ConvertClip(ImportContext& ctx, const Node& node) {
  ClipParams p;
  p.min = std::numeric_limits<float>::lowest();
  p.max = std::numeric_limits<float>::max();
  if (ctx.opset < 11) {
    p.min = FloatAttribute(ctx, node, "min", p.min);
    p.max = FloatAttribute(ctx, node, "max", p.max);
  } else {
    auto bound = [&](int index, float& value) {
      if (!HasInput(node, index)) return;
      const ConstValue& v = ctx.ConstInput(node, index);
      if (v.size() != 1) ctx.Fail(node, "expects a scalar bound as input " + std::to_string(index));
      value = static_cast<float>(v.AsDouble(0));
    };
    bound(1, p.min);
    bound(2, p.max);
  }
  if (p.min > p.max) ctx.Fail(node, "has min greater than max");
  EmitLayer(ctx, node, Layer(LayerType::kClip, p), {&ctx.ComputeInput(node, 0)});
}

void ConvertLRN(ImportContext& ctx, const Node& node) {
  LRNParams p;
  p.local_size = IntAttribute(ctx, node, "size", 0);
  if (p.local_size <= 0) ctx.Fail(node, "lacks a positive 'size'");
  p.alpha = FloatAttribute(ctx, node, "alpha", 1e-4f);
  p.beta = FloatAttribute(ctx, node, "beta", 0.75f);
  p.k = FloatAttribute(ctx, node, "bias", 1.0f);
  EmitLayer(ctx, node, Layer(LayerType::kLRN, p), {&ctx.ComputeInput(node, 0)});
}

// Inference-mode batch norm reduces to y = scale[c] * x + shift[c].
void ConvertBatchNorm(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  if (x.shape.size() < 2) ctx.Fail(node, "expects an input with a channel dimension");
  if (ctx.opset < 9 && IntAttribute(ctx, node, "spatial", 1) != 1) {
    ctx.Fail(node, "has spatial 0 (per-activation statistics), which is not supported");
  }
  if (IntAttribute(ctx, node, "training_mode", 0) != 0) {  // opset 14
    ctx.Fail(node, "has training_mode 1 (batch statistics), which is not supported");
  }
  const int64_t channels = x.shape[1];
  const char* names[] = {"scale", "B", "mean", "var"};
  const ConstValue* inputs[4];
  for (int i = 0; i < 4; ++i) {
    inputs[i] = &FloatConst(ctx, node, i + 1);
    if (inputs[i]->size() != channels) {
      ctx.Fail(node, std::string("has ") + names[i] + " of " + std::to_string(inputs[i]->size()) +
                         " values for " + std::to_string(channels) + " channels");
    }
  }
  const double epsilon = FloatAttribute(ctx, node, "epsilon", 1e-5f);
  std::vector<float> scale(channels), shift(channels);
  for (int64_t c = 0; c < channels; ++c) {
    const double s = inputs[0]->floats[c] / std::sqrt(inputs[3]->floats[c] + epsilon);
    scale[c] = static_cast<float>(s);
    shift[c] = static_cast<float>(inputs[1]->floats[c] - inputs[2]->floats[c] * s);
  }
  LayerDef layer = Layer(LayerType::kChannelAffine);
  layer.blobs.emplace_back(Shape{channels}, std::move(scale));
  layer.blobs.emplace_back(Shape{channels}, std::move(shift));
  EmitLayer(ctx, node, std::move(layer), {&x});
}

// Constant padding only; pads are an attribute before opset 11 and an input from 11 on.
void ConvertPad(ImportContext& ctx, const Node& node) {
  const ComputeTensor& x = ctx.ComputeInput(node, 0);
  const std::string mode = StringAttribute(ctx, node, "mode", "constant");
  if (mode != "constant") ctx.Fail(node, "has mode '" + mode + "'; only 'constant' is supported");
  PadParams p;
  if (ctx.opset < 11) {
    p.pads = IntsAttribute(ctx, node, "pads", {});
    p.value = FloatAttribute(ctx, node, "value", 0.0f);
  } else {
    const ConstValue& pads = ctx.ConstInput(node, 1);
    if (!pads.is_int()) ctx.Fail(node, "expects integer pads");
    p.pads = pads.ints;
    if (HasInput(node, 3)) {  // opset 18
      ctx.Fail(node, "has an axes input, which is not supported (pads must cover every dim)");
    }
    if (HasInput(node, 2)) {
      const ConstValue& value = ctx.ConstInput(node, 2);
      if (value.size() != 1) ctx.Fail(node, "expects a scalar constant_value");
      p.value = static_cast<float>(value.AsDouble(0));
    }
  }
  if (p.pads.size() != 2 * x.shape.size()) {
    ctx.Fail(node, "has " + std::to_string(p.pads.size()) + " pads for a rank-" +
                       std::to_string(x.shape.size()) + " input; expected " +
                       std::to_string(2 * x.shape.size()));
  }
  for (int64_t v : p.pads) {
    if (v < 0) ctx.Fail(node, "has negative pads (cropping), which is not supported");
  }
  EmitLayer(ctx, node, Layer(LayerType::kPad, p), {&x});
}

// Opset < 13 softmax coerces the input to 2-D at `axis` (default 1); opset 13 works on one axis
// (default -1). LogSoftmax has the same axis rules.
void ConvertSoftmax(ImportContext& ctx, const Node& node) {
  SoftmaxParams p;
  p.log = node.op_type() == "LogSoftmax";
  p.flatten_from_axis = ctx.opset < 13;
  p.axis = IntAttribute(ctx, node, "axis", ctx.opset < 13 ? 1 : -1);
  EmitLayer(ctx, node, Layer(LayerType::kSoftmax, p), {&ctx.ComputeInput(node, 0)});
}

// Dropout is the identity at inference; from opset 12 an input can switch training on, which
// drops at random and is refused rather than run wrong.
void ConvertDropout(ImportContext& ctx, const Node& node) {
  if (HasInput(node, 2)) {
    const ConstValue& training = ctx.ConstInput(node, 2);
    if (training.size() != 1 || training.AsInt(0) != 0) {
      ctx.Fail(node, "has training_mode true (random dropping), which is not supported");
    }
  }
  EmitLayer(ctx, node, Layer(LayerType::kDropout), {&ctx.ComputeInput(node, 0)});
}

void ConvertIdentity(ImportContext& ctx, const Node& node) {
  EmitLayer(ctx, node, Layer(LayerType::kIdentity), {&ctx.ComputeInput(node, 0)});
}

// Image tensors are float already, so only a cast to float is representable (as an identity).
void ConvertCast(ImportContext& ctx, const Node& node) {
  if (IntAttribute(ctx, node, "to", 0) != onnx::TensorProto::FLOAT) {
    ctx.Fail(node, "casts an image tensor to a type other than float, which is not supported");
  }
  ConvertIdentity(ctx, node);
}

const std::map<std::string, Converter>& Converters() {
  static const std::map<std::string, Converter> converters = {
      {"Conv", ConvertConv},
      {"MaxPool", ConvertPool},
      {"AveragePool", ConvertPool},
      {"GlobalAveragePool", ConvertGlobalPool},
      {"GlobalMaxPool", ConvertGlobalPool},
      {"Relu", ConvertRelu},
      {"LeakyRelu", ConvertRelu},
      {"Clip", ConvertClip},
      {"LRN", ConvertLRN},
      {"BatchNormalization", ConvertBatchNorm},
      {"Pad", ConvertPad},
      {"Softmax", ConvertSoftmax},
      {"LogSoftmax", ConvertSoftmax},
      {"Dropout", ConvertDropout},
      {"Identity", ConvertIdentity},
      {"Cast", ConvertCast},
      {"Gemm", ConvertGemm},
      {"MatMul", ConvertMatMul},
      {"Add", ConvertElementwise},
      {"Sub", ConvertElementwise},
      {"Mul", ConvertElementwise},
      {"Div", ConvertElementwise},
      {"Sum", ConvertSum},
      {"Flatten", ConvertFlatten},
      {"Reshape", ConvertReshape},
      {"Concat", ConvertConcat},
      {"Squeeze", ConvertSqueeze},
      {"Unsqueeze", ConvertSqueeze},
      {"Pow", ConvertBinary},
      {"Max", ConvertBinary},
      {"Min", ConvertBinary},
      {"Sqrt", ConvertUnary},
      {"Exp", ConvertUnary},
      {"Log", ConvertUnary},
      {"Abs", ConvertUnary},
      {"Neg", ConvertUnary},
      {"Sigmoid", ConvertUnary},
      {"Tanh", ConvertUnary},
      {"Erf", ConvertUnary},
      {"Reciprocal", ConvertUnary},
      {"LayerNormalization", ConvertLayerNorm},
      {"Transpose", ConvertTranspose},
      {"Expand", ConvertExpand},
      {"ReduceMean", ConvertReduce},
      {"ReduceSum", ConvertReduce},
      {"ReduceMax", ConvertReduce},
      {"ReduceL2", ConvertReduce},
      {"ReduceLogSumExp", ConvertReduce},
      {"Slice", ConvertSlice},
      {"Gather", ConvertGather},
      {"Split", ConvertSplit},
      {"LpNormalization", ConvertLpNormalization},
      {"Einsum", ConvertEinsum},
      {"Tile", ConvertTile},
  };
  return converters;
}

}  // namespace

void EmitLayer(ImportContext& ctx, const onnx::NodeProto& node, LayerDef layer,
               const std::vector<const ComputeTensor*>& inputs) {
  for (int i = 1; i < node.output_size(); ++i) {
    const auto it = ctx.readers.find(node.output(i));
    if (!node.output(i).empty() && it != ctx.readers.end() && it->second > 0) {
      ctx.Fail(node, "has its output " + std::to_string(i) + " ('" + node.output(i) +
                         "') read, but only the first output is supported");
    }
  }
  EmitNamedLayer(ctx, node, node.output(0), std::move(layer), inputs);
}

const ComputeTensor& EmitNamedLayer(ImportContext& ctx, const onnx::NodeProto& node,
                                    const std::string& name, LayerDef layer,
                                    const std::vector<const ComputeTensor*>& inputs) {
  if (ctx.IsCompute(name) || ctx.IsConstant(name)) {
    ctx.Fail(node, "would write the tensor '" + name + "', which already exists");
  }
  layer.name = name;
  layer.source_type = node.op_type();
  std::vector<Shape> shapes;
  for (const ComputeTensor* in : inputs) {
    layer.inputs.push_back(in->layer);
    shapes.push_back(in->shape);
  }
  Shape shape;
  try {
    shape = InferOutputShape(layer, shapes);
  } catch (const Error& e) {
    throw Error(ctx.path + ": " + e.what());
  }
  ctx.def->layers.push_back(std::move(layer));
  return ctx.compute[name] = ComputeTensor{name, std::move(shape)};
}

void EmitConstantLayer(ImportContext& ctx, const std::string& name, const ConstValue& value) {
  LayerDef constant;
  constant.name = name;
  constant.source_type = "Constant";
  constant.type = LayerType::kConstant;
  constant.blobs.emplace_back(value.shape, value.floats);
  ctx.compute[name] = ComputeTensor{name, value.shape};
  ctx.def->layers.push_back(std::move(constant));
}

int64_t GatherIndex(const ImportContext& ctx, const onnx::NodeProto& node, int64_t index,
                    int64_t dim) {
  const int64_t j = index < 0 ? index + dim : index;
  if (j < 0 || j >= dim) {
    ctx.Fail(node, "has index " + std::to_string(index) + " out of range for size " +
                       std::to_string(dim));
  }
  return j;
}

namespace {

// An op on constants only that folding does not evaluate (BoQ's learned queries expanded to the
// export's batch of 1, then a MatMul, Softmax, LayerNorm of them): its first input becomes a
// kConstant layer, repeated over the batch, and the op is converted as on any computed tensor.
void ComputeOnConstants(ImportContext& ctx, const onnx::NodeProto& node) {
  for (const std::string& input : node.input()) {
    if (!input.empty() && ctx.IsCompute(input)) return;
  }
  const ConstValue& c = ctx.ConstInput(node, 0);
  if (c.is_int() || c.shape.size() < 2 || c.shape[0] != 1) {
    ctx.Fail(node, "computes on constants only, which is not evaluated at load time; its input '" +
                       node.input(0) + "' of shape " + ShapeToString(c.shape) +
                       " cannot be computed per image either (that needs a float tensor of 2 or "
                       "more dims, the first 1)");
  }
  EmitConstantLayer(ctx, node.input(0), c);
}

}  // namespace

bool TryConvertNode(ImportContext& ctx, const onnx::NodeProto& node) {
  const auto it = Converters().find(node.op_type());
  if (it == Converters().end() || node.output_size() == 0) return false;
  ComputeOnConstants(ctx, node);
  it->second(ctx, node);
  return true;
}

}  // namespace vprfilter::onnx_import
