#include "vprfilter/network/network_def.h"

#include <algorithm>
#include <map>

#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

[[noreturn]] void Fail(const LayerDef& layer, const std::string& what) {
  throw Error("layer '" + layer.name + "' (" + layer.source_type + "): " + what);
}

void ExpectInputs(const LayerDef& layer, const std::vector<Shape>& in, size_t count) {
  if (in.size() != count) {
    Fail(layer, "expects " + std::to_string(count) + " input(s), got " + std::to_string(in.size()));
  }
}

void ExpectRank4(const LayerDef& layer, const Shape& s) {
  if (s.size() != 4) Fail(layer, "expects a 4-D input (N x C x H x W), got " + ShapeToString(s));
}

// Sizes computed from file-provided numbers (kernel 1e15, pads 1e18) must not wrap around.
int64_t Add(const LayerDef& layer, int64_t a, int64_t b) {
  int64_t r;
  if (__builtin_add_overflow(a, b, &r)) {
    Fail(layer, std::to_string(a) + " + " + std::to_string(b) + " overflows int64");
  }
  return r;
}

int64_t Mul(const LayerDef& layer, int64_t a, int64_t b) {
  int64_t r;
  if (__builtin_mul_overflow(a, b, &r)) {
    Fail(layer, std::to_string(a) + " * " + std::to_string(b) + " overflows int64");
  }
  return r;
}

// "layer 'conv1' (Convolution) <what>", the prefix CheckedNumElements puts before the shape.
std::string Where(const LayerDef& layer, const std::string& what) {
  return "layer '" + layer.name + "' (" + layer.source_type + ") " + what;
}

int64_t NormalizeAxis(const LayerDef& layer, int64_t axis, size_t rank) {
  const int64_t r = static_cast<int64_t>(rank);
  if (axis < 0) axis += r;
  if (axis < 0 || axis >= r) Fail(layer, "axis out of range for rank " + std::to_string(rank));
  return axis;
}

// Output length of a sliding window. Ceil mode follows Caffe: round up, then drop a last window
// that would start inside the end padding.
int64_t WindowOutput(const LayerDef& layer, int64_t in, int64_t kernel, int64_t stride,
                     int64_t pad_begin, int64_t pad_end, int64_t dilation, bool ceil_mode) {
  if (kernel <= 0 || stride <= 0 || dilation <= 0) {
    Fail(layer, "kernel " + std::to_string(kernel) + ", stride " + std::to_string(stride) +
                    " and dilation " + std::to_string(dilation) + " must be positive");
  }
  if (pad_begin < 0 || pad_end < 0) {
    Fail(layer, "padding " + std::to_string(pad_begin) + "+" + std::to_string(pad_end) +
                    " must not be negative");
  }
  const int64_t extent = Add(layer, Mul(layer, dilation, kernel - 1), 1);
  const int64_t span = Add(layer, in, Add(layer, pad_begin, pad_end)) - extent;
  if (span < 0) {
    Fail(layer, "window " + std::to_string(extent) + " does not fit input " + std::to_string(in) +
                    " with padding " + std::to_string(pad_begin) + "+" + std::to_string(pad_end));
  }
  if (!ceil_mode) return span / stride + 1;
  int64_t out = Add(layer, span, stride - 1) / stride + 1;
  if ((out - 1) * stride >= in + pad_begin) --out;
  return out;
}

Shape ReshapeTarget(const LayerDef& layer, const ReshapeParams& p, const Shape& in) {
  Shape out = p.shape;
  if (out.empty()) Fail(layer, "empty target shape");
  out[0] = in[0];  // the batch dimension is always kept
  int infer = -1;
  int64_t known = 1;
  for (size_t i = 1; i < out.size(); ++i) {
    if (out[i] < -1) Fail(layer, "negative dimension in the target shape");
    if (out[i] == 0) {
      if (i >= in.size()) Fail(layer, "0 in target shape beyond the input rank");
      out[i] = in[i];
    }
    if (out[i] == -1) {
      if (infer >= 0) Fail(layer, "more than one -1 in the target shape");
      infer = static_cast<int>(i);
    } else {
      known = Mul(layer, known, out[i]);
    }
  }
  const int64_t per_image = NumElements(in) / std::max<int64_t>(in[0], 1);
  if (infer >= 0) {
    if (known == 0 || per_image % known != 0) Fail(layer, "cannot infer -1 in the target shape");
    out[infer] = per_image / known;
  }
  if (NumElements(out) / std::max<int64_t>(out[0], 1) != per_image) {
    Fail(layer, "cannot reshape " + ShapeToString(in) + " to " + ShapeToString(out));
  }
  return out;
}

// numpy broadcasting: dims aligned at the end, each pair equal or one of them 1. The batch must
// stay dimension 0, so the second operand may not have more dims than the first.
Shape BroadcastShape(const LayerDef& layer, const Shape& a, const Shape& b) {
  if (b.size() > a.size()) {
    Fail(layer, "operand of shape " + ShapeToString(b) + " has more dimensions than the tensor " +
                    ShapeToString(a) + " (the batch must stay the first dimension)");
  }
  Shape out = a;
  const size_t offset = a.size() - b.size();
  for (size_t d = 0; d < b.size(); ++d) {
    int64_t& o = out[offset + d];
    if (b[d] == o || b[d] == 1) continue;
    if (o == 1) {
      o = b[d];
      continue;
    }
    Fail(layer, "shapes " + ShapeToString(a) + " and " + ShapeToString(b) + " do not broadcast");
  }
  return out;
}

// The shape of a matmul's right-hand side: the second input or the constant blob 0.
Shape MatMulRight(const LayerDef& layer, const std::vector<Shape>& in) {
  if (in.size() == 2) return in[1];
  if (in.size() != 1 || layer.blobs.empty()) {
    Fail(layer, "expects two inputs, or one input and a constant right-hand side");
  }
  return layer.blobs[0].shape();
}

Shape MatMulShape(const LayerDef& layer, const std::vector<Shape>& in) {
  if (in.empty()) Fail(layer, "expects at least one input");
  const Shape& a = in[0];
  const Shape b = MatMulRight(layer, in);
  if (a.size() < 2 || b.size() < 2) {
    Fail(layer, "multiplies " + ShapeToString(a) + " by " + ShapeToString(b) +
                    "; both operands need at least 2 dimensions");
  }
  const int64_t k = a[a.size() - 1];
  if (b[b.size() - 2] != k) {
    Fail(layer, "inner dimensions differ: " + ShapeToString(a) + " x " + ShapeToString(b));
  }
  Shape batch_a(a.begin(), a.end() - 2), batch_b(b.begin(), b.end() - 2);
  Shape out =
      batch_a.empty() && batch_b.empty() ? Shape{} : BroadcastShape(layer, batch_a, batch_b);
  out.push_back(a[a.size() - 2]);
  out.push_back(b[b.size() - 1]);
  if (std::get<MatMulParams>(layer.params).has_bias) {
    const size_t bias = in.size() == 2 ? 0 : 1;
    if (layer.blobs.size() <= bias || layer.blobs[bias].size() != out.back()) {
      Fail(layer, "expects a bias of " + std::to_string(out.back()) + " values");
    }
  }
  return out;
}

}  // namespace

const char* UnaryOpName(UnaryOp op) {
  switch (op) {
    case UnaryOp::kGeluErf:
      return "gelu_erf";
    case UnaryOp::kGeluTanh:
      return "gelu_tanh";
    case UnaryOp::kErf:
      return "erf";
    case UnaryOp::kSqrt:
      return "sqrt";
    case UnaryOp::kExp:
      return "exp";
    case UnaryOp::kLog:
      return "log";
    case UnaryOp::kAbs:
      return "abs";
    case UnaryOp::kNeg:
      return "neg";
    case UnaryOp::kSigmoid:
      return "sigmoid";
    case UnaryOp::kTanh:
      return "tanh";
    case UnaryOp::kReciprocal:
      return "reciprocal";
  }
  return "?";
}

const char* ReduceOpName(ReduceOp op) {
  switch (op) {
    case ReduceOp::kMean:
      return "mean";
    case ReduceOp::kSum:
      return "sum";
    case ReduceOp::kMax:
      return "max";
    case ReduceOp::kL2:
      return "l2";
    case ReduceOp::kLogSumExp:
      return "log_sum_exp";
  }
  return "?";
}

const char* BinaryOpName(BinaryOp op) {
  switch (op) {
    case BinaryOp::kAdd:
      return "add";
    case BinaryOp::kSub:
      return "sub";
    case BinaryOp::kMul:
      return "mul";
    case BinaryOp::kDiv:
      return "div";
    case BinaryOp::kPow:
      return "pow";
    case BinaryOp::kMax:
      return "max";
    case BinaryOp::kMin:
      return "min";
  }
  return "?";
}

const char* LayerTypeName(LayerType type) {
  switch (type) {
    case LayerType::kConvolution:
      return "Convolution";
    case LayerType::kReLU:
      return "ReLU";
    case LayerType::kClip:
      return "Clip";
    case LayerType::kPooling:
      return "Pooling";
    case LayerType::kLRN:
      return "LRN";
    case LayerType::kInnerProduct:
      return "InnerProduct";
    case LayerType::kFlatten:
      return "Flatten";
    case LayerType::kReshape:
      return "Reshape";
    case LayerType::kConcat:
      return "Concat";
    case LayerType::kAdd:
      return "Add";
    case LayerType::kDropout:
      return "Dropout";
    case LayerType::kIdentity:
      return "Identity";
    case LayerType::kSoftmax:
      return "Softmax";
    case LayerType::kChannelAffine:
      return "ChannelAffine";
    case LayerType::kPad:
      return "Pad";
    case LayerType::kMatMul:
      return "MatMul";
    case LayerType::kLayerNorm:
      return "LayerNorm";
    case LayerType::kUnary:
      return "Unary";
    case LayerType::kBinary:
      return "Binary";
    case LayerType::kTranspose:
      return "Transpose";
    case LayerType::kConstant:
      return "Constant";
    case LayerType::kReduce:
      return "Reduce";
    case LayerType::kSlice:
      return "Slice";
  }
  return "?";
}

const char* ModelFormatName(ModelFormat format) {
  return format == ModelFormat::kCaffe ? "caffe" : "onnx";
}

ModelFormat ModelFormatFromString(const std::string& text, const std::string& what) {
  if (text == "caffe") return ModelFormat::kCaffe;
  if (text == "onnx") return ModelFormat::kOnnx;
  throw Error(what + " must be \"caffe\" or \"onnx\", got \"" + text + "\"");
}

int NetworkDef::FindLayer(const std::string& layer_name) const {
  for (size_t i = 0; i < layers.size(); ++i) {
    if (layers[i].name == layer_name) return static_cast<int>(i);
  }
  return -1;
}

namespace {

Shape UncheckedOutputShape(const LayerDef& layer, const std::vector<Shape>& in) {
  switch (layer.type) {
    case LayerType::kConvolution: {
      ExpectInputs(layer, in, 1);
      ExpectRank4(layer, in[0]);
      const auto& p = std::get<ConvolutionParams>(layer.params);
      if (p.out_channels <= 0) {
        Fail(layer,
             "needs a positive number of output channels, got " + std::to_string(p.out_channels));
      }
      if (p.groups <= 0 || in[0][1] % p.groups != 0 || p.out_channels % p.groups != 0) {
        Fail(layer, "group " + std::to_string(p.groups) + " does not divide input channels " +
                        std::to_string(in[0][1]) + " and output channels " +
                        std::to_string(p.out_channels));
      }
      // The weights too: out_channels and the kernel come from the file.
      CheckedNumElements({p.out_channels, in[0][1] / p.groups, p.kernel_h, p.kernel_w},
                         Where(layer, "weights"));
      return {in[0][0], p.out_channels,
              WindowOutput(layer, in[0][2], p.kernel_h, p.stride_h, p.pad_top, p.pad_bottom,
                           p.dilation_h, false),
              WindowOutput(layer, in[0][3], p.kernel_w, p.stride_w, p.pad_left, p.pad_right,
                           p.dilation_w, false)};
    }
    case LayerType::kPooling: {
      ExpectInputs(layer, in, 1);
      ExpectRank4(layer, in[0]);
      const auto& p = std::get<PoolingParams>(layer.params);
      if (p.global) return {in[0][0], in[0][1], 1, 1};
      return {in[0][0], in[0][1],
              WindowOutput(layer, in[0][2], p.kernel_h, p.stride_h, p.pad_top, p.pad_bottom, 1,
                           p.ceil_mode),
              WindowOutput(layer, in[0][3], p.kernel_w, p.stride_w, p.pad_left, p.pad_right, 1,
                           p.ceil_mode)};
    }
    case LayerType::kReLU:
    case LayerType::kClip:
    case LayerType::kDropout:
    case LayerType::kIdentity:
      ExpectInputs(layer, in, 1);
      return in[0];
    case LayerType::kLRN:
    case LayerType::kChannelAffine:
      ExpectInputs(layer, in, 1);
      if (in[0].size() < 2) Fail(layer, "expects a channel dimension");
      return in[0];
    case LayerType::kSoftmax:
      ExpectInputs(layer, in, 1);
      NormalizeAxis(layer, std::get<SoftmaxParams>(layer.params).axis, in[0].size());
      return in[0];
    case LayerType::kInnerProduct: {
      ExpectInputs(layer, in, 1);
      const auto& p = std::get<InnerProductParams>(layer.params);
      if (p.out_features <= 0) Fail(layer, "needs a positive number of outputs");
      if (in[0].empty()) Fail(layer, "expects an input with a batch dimension");
      const Shape per_image(in[0].begin() + 1, in[0].end());
      CheckedNumElements({p.out_features, NumElements(per_image)}, Where(layer, "weights"));
      return {in[0][0], p.out_features};
    }
    case LayerType::kFlatten: {
      ExpectInputs(layer, in, 1);
      const int64_t axis = std::get<FlattenParams>(layer.params).axis;
      if (axis < 1 || axis > static_cast<int64_t>(in[0].size())) {
        Fail(layer, "only flattening from an axis >= 1 (keeping the batch) is supported");
      }
      int64_t inner = 1;
      for (size_t i = static_cast<size_t>(axis); i < in[0].size(); ++i) {
        inner = Mul(layer, inner, in[0][i]);
      }
      Shape out(in[0].begin(), in[0].begin() + axis);
      out.push_back(inner);
      return out;
    }
    case LayerType::kReshape:
      ExpectInputs(layer, in, 1);
      return ReshapeTarget(layer, std::get<ReshapeParams>(layer.params), in[0]);
    case LayerType::kConcat: {
      if (in.empty()) Fail(layer, "expects at least one input");
      const int64_t axis =
          NormalizeAxis(layer, std::get<ConcatParams>(layer.params).axis, in[0].size());
      Shape out = in[0];
      for (size_t i = 1; i < in.size(); ++i) {
        if (in[i].size() != out.size()) Fail(layer, "inputs of different rank");
        for (size_t d = 0; d < out.size(); ++d) {
          if (static_cast<int64_t>(d) == axis) continue;
          if (in[i][d] != out[d]) {
            Fail(layer, "input shapes " + ShapeToString(in[0]) + " and " + ShapeToString(in[i]) +
                            " differ outside the concat axis");
          }
        }
        out[axis] = Add(layer, out[axis], in[i][axis]);
      }
      return out;
    }
    case LayerType::kAdd: {
      if (in.empty()) Fail(layer, "expects at least one input");
      for (const auto& s : in) {
        if (s != in[0]) {
          Fail(layer, "input shapes " + ShapeToString(in[0]) + " and " + ShapeToString(s) +
                          " differ (broadcasting is not supported)");
        }
      }
      return in[0];
    }
    case LayerType::kPad: {
      ExpectInputs(layer, in, 1);
      const auto& p = std::get<PadParams>(layer.params);
      if (p.pads.size() != 2 * in[0].size()) {
        Fail(layer, "expects " + std::to_string(2 * in[0].size()) + " pad values");
      }
      Shape out = in[0];
      for (size_t d = 0; d < out.size(); ++d) {
        out[d] = Add(layer, out[d], Add(layer, p.pads[d], p.pads[d + out.size()]));
        if (out[d] <= 0) Fail(layer, "padding removes the whole tensor");
      }
      if (p.pads[0] != 0 || p.pads[out.size()] != 0) Fail(layer, "padding the batch dimension");
      return out;
    }
    case LayerType::kMatMul:
      return MatMulShape(layer, in);
    case LayerType::kLayerNorm: {
      ExpectInputs(layer, in, 1);
      const int64_t axis =
          NormalizeAxis(layer, std::get<LayerNormParams>(layer.params).axis, in[0].size());
      if (axis == 0) Fail(layer, "normalising over the batch dimension is not supported");
      int64_t normalised = 1;
      for (size_t d = static_cast<size_t>(axis); d < in[0].size(); ++d) {
        normalised = Mul(layer, normalised, in[0][d]);
      }
      if (layer.blobs.size() != 2 || layer.blobs[0].size() != normalised ||
          layer.blobs[1].size() != normalised) {
        Fail(layer, "expects a scale and a bias of " + std::to_string(normalised) + " values");
      }
      return in[0];
    }
    case LayerType::kUnary:
      ExpectInputs(layer, in, 1);
      return in[0];
    case LayerType::kBinary: {
      if (in.size() == 2) return BroadcastShape(layer, in[0], in[1]);
      if (in.size() != 1 || layer.blobs.size() != 1) {
        Fail(layer, "expects two inputs, or one input and a constant operand");
      }
      return BroadcastShape(layer, in[0], layer.blobs[0].shape());
    }
    case LayerType::kTranspose: {
      ExpectInputs(layer, in, 1);
      const auto& perm = std::get<TransposeParams>(layer.params).perm;
      std::vector<bool> seen(in[0].size(), false);
      if (perm.size() != in[0].size()) {
        Fail(layer, "permutation of " + std::to_string(perm.size()) + " dims for a rank-" +
                        std::to_string(in[0].size()) + " input");
      }
      Shape out(perm.size());
      for (size_t d = 0; d < perm.size(); ++d) {
        if (perm[d] < 0 || perm[d] >= static_cast<int64_t>(perm.size()) || seen[perm[d]]) {
          Fail(layer, "perm is not a permutation of the input's dimensions");
        }
        seen[perm[d]] = true;
        out[d] = in[0][perm[d]];
      }
      if (perm[0] != 0) Fail(layer, "moving the batch dimension is not supported");
      return out;
    }
    case LayerType::kConstant: {
      ExpectInputs(layer, in, 0);
      if (layer.blobs.size() != 1 || layer.blobs[0].rank() < 2 || layer.blobs[0].dim(0) != 1) {
        Fail(layer, "expects one constant of 2 or more dimensions, the first (the batch) 1");
      }
      return layer.blobs[0].shape();
    }
    case LayerType::kReduce: {
      ExpectInputs(layer, in, 1);
      const auto& p = std::get<ReduceParams>(layer.params);
      if (p.axes.empty()) Fail(layer, "reduces no dimension");
      for (size_t i = 0; i < p.axes.size(); ++i) {
        if (p.axes[i] <= 0 || p.axes[i] >= static_cast<int64_t>(in[0].size()) ||
            (i > 0 && p.axes[i] <= p.axes[i - 1])) {
          Fail(layer, "axes must be ascending dims of the input other than the batch (0)");
        }
      }
      Shape out;
      for (size_t d = 0; d < in[0].size(); ++d) {
        const bool reduced =
            std::find(p.axes.begin(), p.axes.end(), static_cast<int64_t>(d)) != p.axes.end();
        if (!reduced) {
          out.push_back(in[0][d]);
        } else if (p.keep_dims) {
          out.push_back(1);
        }
      }
      return out;
    }
    case LayerType::kSlice: {
      ExpectInputs(layer, in, 1);
      const auto& p = std::get<SliceParams>(layer.params);
      const size_t n = p.axes.size();
      if (n == 0 || p.starts.size() != n || p.steps.size() != n || p.counts.size() != n) {
        Fail(layer, "expects axes, starts, steps and counts of the same, non-zero length");
      }
      Shape out = in[0];
      std::vector<bool> dropped(out.size(), false);
      for (size_t i = 0; i < n; ++i) {
        const int64_t axis = p.axes[i];
        if (axis <= 0 || axis >= static_cast<int64_t>(out.size()) ||
            (i > 0 && axis <= p.axes[i - 1])) {
          Fail(layer, "axes must be ascending dims of the input other than the batch (0)");
        }
        const int64_t dim = in[0][axis];
        // The last index read, start + (count - 1) * step, must lie in [0, dim) as the first does.
        int64_t last = 0;
        if (p.counts[i] < 1 || p.steps[i] == 0 || p.starts[i] < 0 || p.starts[i] >= dim ||
            __builtin_mul_overflow(p.counts[i] - 1, p.steps[i], &last) ||
            __builtin_add_overflow(last, p.starts[i], &last) || last < 0 || last >= dim) {
          Fail(layer, "slice of dim " + std::to_string(axis) + " (start " +
                          std::to_string(p.starts[i]) + ", step " + std::to_string(p.steps[i]) +
                          ", count " + std::to_string(p.counts[i]) + ") does not fit its size " +
                          std::to_string(dim));
        }
        if (p.drop_axes && p.counts[i] != 1) Fail(layer, "drops a sliced dim of size other than 1");
        out[axis] = p.counts[i];
        dropped[axis] = p.drop_axes;
      }
      Shape kept;
      for (size_t d = 0; d < out.size(); ++d) {
        if (!dropped[d]) kept.push_back(out[d]);
      }
      return kept;
    }
  }
  Fail(layer, "unknown layer type");
}

}  // namespace

Shape InferOutputShape(const LayerDef& layer, const std::vector<Shape>& in) {
  Shape out = UncheckedOutputShape(layer, in);
  // No layer of a CNN legitimately produces an empty tensor, and none may exceed the tensor limit:
  // both are refused here, naming the layer, rather than when the engine allocates.
  for (int64_t d : out) {
    if (d <= 0) {
      Fail(layer, "output shape " + ShapeToString(out) + " has a dimension that is not positive");
    }
  }
  CheckedNumElements(out, Where(layer, "output"));
  return out;
}

std::vector<Shape> InferShapes(const NetworkDef& def, const Shape& input_shape) {
  if (def.layers.size() > static_cast<size_t>(kMaxLayers)) {
    throw Error("network '" + def.name + "' has " + std::to_string(def.layers.size()) +
                " layers, more than the limit of " + std::to_string(kMaxLayers));
  }
  for (int64_t d : input_shape) {
    if (d <= 0) {
      throw Error("network input '" + def.input_name + "' has shape " + ShapeToString(input_shape) +
                  "; every dimension must be positive");
    }
  }
  CheckedNumElements(input_shape, "network input '" + def.input_name + "'");
  std::map<std::string, size_t> index;  // layer name -> position in `shapes`
  std::vector<Shape> shapes;
  shapes.reserve(def.layers.size() + 1);
  shapes.push_back(input_shape);
  index[def.input_name] = 0;
  for (const LayerDef& layer : def.layers) {
    std::vector<Shape> in;
    for (const std::string& name : layer.inputs) {
      auto it = index.find(name);
      if (it == index.end()) {
        throw Error("layer '" + layer.name + "' reads '" + name +
                    "', which no earlier layer produces");
      }
      in.push_back(shapes[it->second]);
    }
    shapes.push_back(InferOutputShape(layer, in));
    // Outputs are addressed by name: a second producer of one name would silently replace the
    // first for every later reader.
    if (!index.emplace(layer.name, shapes.size() - 1).second) {
      throw Error("layer '" + layer.name + "' (" + layer.source_type +
                  "): duplicate name (an earlier layer or the network input has it)");
    }
  }
  return shapes;
}

}  // namespace vprfilter
