#pragma once

#include <cstdint>
#include <string>
#include <variant>
#include <vector>

#include "vprfilter/core/tensor.h"

namespace vprfilter {

// The importer-neutral description of a CNN: what the Caffe and ONNX importers produce and what the
// engine (Network) executes. Every layer has exactly one output, addressed by the layer's name:
// for Caffe the layer name (the in-place `relu2` is "relu2", distinct from "conv2"), for ONNX the
// node's first output tensor name. Layers are stored in topological order.

enum class LayerType {
  kConvolution,    // blobs: weights (O, I/groups, KH, KW), optional bias (O)
  kReLU,           // params: ReLUParams (negative_slope 0 = plain ReLU)
  kClip,           // ReLU6 and ONNX Clip; params: ClipParams
  kPooling,        // params: PoolingParams
  kLRN,            // across channels; params: LRNParams
  kInnerProduct,   // Caffe InnerProduct / ONNX Gemm; params: InnerProductParams; blobs: weights
                   // (O, I), bias (O) if has_bias. Input of any rank is flattened from axis 1.
  kFlatten,        // params: FlattenParams
  kReshape,        // params: ReshapeParams (a concrete target shape per image, see below)
  kConcat,         // params: ConcatParams
  kAdd,            // element-wise sum of its inputs (same shapes)
  kDropout,        // identity at inference
  kIdentity,       // identity (ONNX Identity)
  kSoftmax,        // params: SoftmaxParams (LogSoftmax too)
  kChannelAffine,  // y = scale[c] * x + shift[c]: BatchNorm (inference) and Caffe Scale, already
                   // reduced by the importer; blobs: scale (C), shift (C)
  kPad,            // constant padding; params: PadParams
  // The transformer and head family (N-D tensors, dimension 0 the batch):
  kMatMul,     // numpy matmul of input 0 (..., M, K) with input 1 or, with one input, with blob 0
               // (K x N, or batch dims too); batch dims broadcast; optional bias blob (N) added
               // to the last dimension; params: MatMulParams
  kLayerNorm,  // normalised over the dims from `axis` on; blobs: scale, bias (their product
               // shape); params: LayerNormParams
  kUnary,      // element-wise function; params: UnaryParams
  kBinary,     // element-wise binary op with numpy broadcasting of input 0 with input 1 or, with
               // one input, with blob 0 (a constant); params: BinaryParams
  kTranspose,  // permutation of the dimensions (the batch stays first); params: TransposeParams
  kConstant,   // no inputs; blob 0 (first dim 1) repeated over the batch: a class token that is
               // concatenated with computed tokens
  kReduce,     // a reduction over some dims (never the batch); params: ReduceParams
  kSlice,      // a strided window of some dims (never the batch), which may then be dropped;
               // params: SliceParams
};

const char* LayerTypeName(LayerType type);

struct ConvolutionParams {
  int64_t out_channels = 0;
  int64_t kernel_h = 1, kernel_w = 1;
  int64_t stride_h = 1, stride_w = 1;
  int64_t pad_top = 0, pad_left = 0, pad_bottom = 0, pad_right = 0;
  int64_t dilation_h = 1, dilation_w = 1;  // 1 = no dilation (Caffe/ONNX convention)
  int64_t groups = 1;
  bool has_bias = true;
};

struct InnerProductParams {
  int64_t out_features = 0;
  bool has_bias = true;
};

struct ReLUParams {
  float negative_slope = 0.0f;
};

struct ClipParams {
  float min = 0.0f;
  float max = 6.0f;
};

enum class PoolMethod { kMax, kAverage };

struct PoolingParams {
  PoolMethod method = PoolMethod::kMax;
  bool global = false;  // kernel = whole input map; kernel/stride/pads ignored
  int64_t kernel_h = 1, kernel_w = 1;
  int64_t stride_h = 1, stride_w = 1;
  int64_t pad_top = 0, pad_left = 0, pad_bottom = 0, pad_right = 0;
  // Output size rounding: Caffe always rounds up (and then drops a last window that would start in
  // the bottom/right padding); ONNX rounds down unless ceil_mode = 1 (same rule as Caffe then).
  bool ceil_mode = false;
  // Average pooling divisor. Caffe: windows are clipped to the explicitly padded input
  // (pads count, the extra ceil-mode border does not): kCaffe. ONNX: count_include_pad 0 or 1.
  enum class AverageDivisor { kExcludePadding, kIncludePadding, kCaffe };
  AverageDivisor divisor = AverageDivisor::kExcludePadding;
};

struct LRNParams {
  int64_t local_size = 5;
  float alpha = 1e-4f;  // as written in the model; the formula divides it by local_size
  float beta = 0.75f;
  float k = 1.0f;
};

struct FlattenParams {
  int64_t axis = 1;  // output keeps dims[0:axis] and merges dims[axis:] into one (Caffe)
};

struct ReshapeParams {
  // Target shape including the batch dimension as written in the model, with ONNX semantics:
  // 0 copies the input dimension, -1 is inferred. The batch entry (index 0) must be 0, -1 or equal
  // to the batch the model was exported with; the engine always keeps the batch dimension.
  Shape shape;
};

struct ConcatParams {
  int64_t axis = 1;  // negative counts from the end
};

struct SoftmaxParams {
  int64_t axis = 1;  // negative counts from the end
  // ONNX opset < 13 flattens dims [axis:] into one before the softmax; Caffe and opset >= 13 do
  // not.
  bool flatten_from_axis = false;
  bool log = false;  // log(softmax(x)) computed as one primitive (ONNX LogSoftmax)
};

struct PadParams {
  // ONNX layout: begin pads of every dim, then end pads of every dim (rank 4 -> 8 values).
  std::vector<int64_t> pads;
  float value = 0.0f;
};

struct MatMulParams {
  bool has_bias = false;  // blob 1 (or blob 0 with two inputs): N values added per output column
};

struct LayerNormParams {
  int64_t axis = -1;  // the normalised dims are [axis, rank); negative counts from the end
  float epsilon = 1e-5f;
};

enum class UnaryOp {
  kGeluErf,
  kGeluTanh,
  kErf,
  kSqrt,
  kExp,
  kLog,
  kAbs,
  kNeg,
  kSigmoid,
  kTanh,
  kReciprocal
};
const char* UnaryOpName(UnaryOp op);

struct UnaryParams {
  UnaryOp op = UnaryOp::kSqrt;
};

enum class BinaryOp { kAdd, kSub, kMul, kDiv, kPow, kMax, kMin };
const char* BinaryOpName(BinaryOp op);

struct BinaryParams {
  BinaryOp op = BinaryOp::kAdd;
  // With one input: the constant (blob 0) is the left operand (1 - x, 1 / x), not the right.
  bool constant_first = false;
};

enum class ReduceOp { kMean, kSum, kMax, kL2, kLogSumExp };
const char* ReduceOpName(ReduceOp op);

struct ReduceParams {
  ReduceOp op = ReduceOp::kSum;
  std::vector<int64_t> axes;  // the reduced dims, ascending, none of them 0 (the batch)
  bool keep_dims = true;      // reduced dims stay as 1s (ONNX keepdims)
};

struct TransposeParams {
  std::vector<int64_t> perm;  // output dim d is input dim perm[d]; perm[0] must be 0
};

struct SliceParams {
  // Per sliced dim, concrete (the importer resolves ONNX's negative indices and clamping): the
  // dim (ascending, none of them 0), its first index, the step (negative walks backwards) and
  // the output size (at least 1).
  std::vector<int64_t> axes, starts, steps, counts;
  // The sliced dims, each of size 1, are removed from the output: ONNX Gather with a scalar
  // index.
  bool drop_axes = false;
};

using LayerParams =
    std::variant<std::monostate, ConvolutionParams, InnerProductParams, ReLUParams, ClipParams,
                 PoolingParams, LRNParams, FlattenParams, ReshapeParams, ConcatParams,
                 SoftmaxParams, PadParams, MatMulParams, LayerNormParams, UnaryParams, BinaryParams,
                 TransposeParams, ReduceParams, SliceParams>;

struct LayerDef {
  std::string name;         // the addressable output name
  std::string source_type;  // the type as written in the model file, for messages
  LayerType type = LayerType::kIdentity;
  std::vector<std::string> inputs;  // names of the producing layers (or the network input)
  LayerParams params;
  std::vector<Tensor> blobs;  // learned parameters, order documented per LayerType
};

// The most layers a NetworkDef (and the Caffe prototxt or ONNX graph it comes from) may have.
// The largest CNNs have a few thousand; a file declaring more is refused before it is converted.
inline constexpr int kMaxLayers = 100000;

// The file format a network was imported from.
enum class ModelFormat { kCaffe, kOnnx };
const char* ModelFormatName(ModelFormat format);  // "caffe" | "onnx"
// "caffe" or "onnx"; Error naming `what` and the text otherwise.
ModelFormat ModelFormatFromString(const std::string& text, const std::string& what);

struct NetworkDef {
  std::string name;
  std::string input_name = "data";
  Shape input_shape;             // N x C x H x W as declared by the model (N is not binding)
  std::vector<LayerDef> layers;  // topological order, the input not included
  ModelFormat source_format = ModelFormat::kCaffe;  // the importer that made it
  std::vector<std::string> source_files;

  // Index of the layer named `name`, or -1.
  int FindLayer(const std::string& name) const;
};

// Output shape of `layer` (batch dimension included) given the shapes of its inputs. Throws Error
// naming the layer when the inputs do not fit (e.g. channel mismatch, kernel larger than input),
// a parameter is out of range, a size overflows int64, or the output or weights would have more
// than kMaxTensorElements.
Shape InferOutputShape(const LayerDef& layer, const std::vector<Shape>& input_shapes);

// Shapes of every layer's output for the given input shape, in layer order; the first entry is
// the network input. Throws Error naming the layer on a mismatch, an unknown input name, a
// duplicate layer name, a dimension that is not positive, or a tensor (output or weights) of more
// than kMaxTensorElements; Error when there are more than kMaxLayers layers. Every size is
// computed with overflow checks.
std::vector<Shape> InferShapes(const NetworkDef& def, const Shape& input_shape);

}  // namespace vprfilter
