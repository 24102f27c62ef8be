// Caffe deploy.prototxt -> NetworkDef. The weights (.caffemodel) are in caffe_weights.cc.

#include "vprfilter/importers/caffe_importer.h"

#include <set>
#include <utility>

#include "importers/caffe_net.h"
#include "importers/caffe_proto_io.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace caffe_io {
namespace {

using caffe_pb::LayerParameter;
using caffe_pb::NetParameter;
using caffe_pb::NetStateRule;

// Caffe's Net::StateMeetsRule for the inference state: phase TEST, level 0, no stages.
bool InferenceStateMeetsRule(const NetStateRule& rule) {
  if (rule.has_phase() && rule.phase() != caffe_pb::TEST) return false;
  if (rule.has_min_level() && 0 < rule.min_level()) return false;
  if (rule.has_max_level() && 0 > rule.max_level()) return false;
  return rule.stage_size() == 0;  // a required stage is never present; not_stage always holds
}

bool InInferenceNet(const LayerParameter& layer) {
  bool included = layer.include_size() == 0;
  for (const auto& rule : layer.exclude()) {
    if (InferenceStateMeetsRule(rule)) included = false;
  }
  for (const auto& rule : layer.include()) {
    if (InferenceStateMeetsRule(rule)) included = true;
  }
  return included;
}

// Converts the layers of one prototxt; knows the file name for messages.
class Converter {
 public:
  explicit Converter(std::string path) : path_(std::move(path)) {}

  NetworkDef Convert(const NetParameter& net);

 private:
  [[noreturn]] void Fail(const LayerParameter& layer, const std::string& what) const {
    throw Error(path_ + ": layer '" + layer.name() + "' (" + layer.type() + "): " + what);
  }
  void ExpectBottoms(const LayerParameter& layer, int count) const {
    if (layer.bottom_size() != count) {
      Fail(layer, "expects " + std::to_string(count) + " bottom(s), has " +
                      std::to_string(layer.bottom_size()));
    }
  }
  void SetInput(const std::string& name, Shape shape);
  void AddInputLayer(const LayerParameter& layer);
  void ClaimName(const std::string& name, const LayerParameter* layer);
  LayerDef ConvertLayer(const LayerParameter& layer) const;
  ConvolutionParams Convolution(const LayerParameter& layer) const;
  PoolingParams Pooling(const LayerParameter& layer) const;
  LayerDef InnerProduct(const LayerParameter& layer) const;
  ReshapeParams Reshape(const LayerParameter& layer) const;

  std::string path_;
  NetworkDef def_;
  bool have_input_ = false;
  std::set<std::string> names_;                  // layer names (and the input) seen so far
  std::map<std::string, std::string> producer_;  // blob name -> name of its current producer
};

void Converter::ClaimName(const std::string& name, const LayerParameter* layer) {
  if (name.empty()) throw Error(path_ + ": a layer of type '" + layer->type() + "' has no name");
  if (!names_.insert(name).second) {
    throw Error(path_ + ": duplicate layer name '" + name +
                "' (layer outputs are addressed by layer name, which must be unique)");
  }
}

void Converter::SetInput(const std::string& name, Shape shape) {
  if (have_input_) {
    throw Error(path_ + ": second network input '" + name + "' (input '" + def_.input_name +
                "' is already declared; only single-input networks are supported)");
  }
  if (shape.size() != 4) {
    throw Error(path_ + ": input '" + name + "' has shape " + ShapeToString(shape) +
                ", expected 4 dimensions (N x C x H x W)");
  }
  for (int64_t d : shape) {
    if (d <= 0) {
      throw Error(path_ + ": input '" + name + "' has shape " + ShapeToString(shape) +
                  "; every dimension must be positive");
    }
  }
  have_input_ = true;
  def_.input_name = name;
  def_.input_shape = std::move(shape);
  producer_[name] = name;
}

void Converter::AddInputLayer(const LayerParameter& layer) {
  if (layer.top_size() != 1 || layer.input_param().shape_size() != 1) {
    Fail(layer, "expects one top and one input_param { shape {} }, has " +
                    std::to_string(layer.top_size()) + " top(s) and " +
                    std::to_string(layer.input_param().shape_size()) + " shape(s)");
  }
  ClaimName(layer.name(), &layer);
  // The input is addressed by its blob name ("data"), like the deprecated `input:` form.
  if (layer.top(0) != layer.name()) ClaimName(layer.top(0), &layer);
  const auto& dims = layer.input_param().shape(0).dim();
  SetInput(layer.top(0), Shape(dims.begin(), dims.end()));
}

NetworkDef Converter::Convert(const NetParameter& net) {
  if (net.layer_size() == 0 && net.layers_size() > 0) {
    throw Error(path_ + ": uses the deprecated V1 'layers' format; convert it with Caffe's " +
                "upgrade_net_proto_text tool");
  }
  // Refused before any layer is converted: the conversion and every later pass over the layers
  // would take time and memory in proportion.
  if (net.layer_size() > kMaxLayers) {
    throw Error(path_ + ": declares " + std::to_string(net.layer_size()) +
                " layers, more than the limit of " + std::to_string(kMaxLayers));
  }
  def_.name = net.name();
  def_.source_format = ModelFormat::kCaffe;
  def_.source_files = {path_};
  if (net.input_size() > 1) {
    throw Error(path_ + ": declares " + std::to_string(net.input_size()) +
                " inputs; only single-input networks are supported");
  }
  if (net.input_size() == 1) {
    names_.insert(net.input(0));
    if (net.input_shape_size() == 1) {
      SetInput(net.input(0),
               Shape(net.input_shape(0).dim().begin(), net.input_shape(0).dim().end()));
    } else if (net.input_shape_size() == 0 && net.input_dim_size() == 4) {
      SetInput(net.input(0), Shape(net.input_dim().begin(), net.input_dim().end()));
    } else {
      throw Error(path_ + ": input '" + net.input(0) +
                  "' needs one input_shape {} or exactly 4 input_dim values, has " +
                  std::to_string(net.input_shape_size()) + " input_shape and " +
                  std::to_string(net.input_dim_size()) + " input_dim");
    }
  }

  for (const LayerParameter& layer : net.layer()) {
    if (!InInferenceNet(layer)) continue;
    if (layer.type() == "Input") {
      AddInputLayer(layer);
      continue;
    }
    LayerDef def = ConvertLayer(layer);  // first, so an unsupported type is the reported error
    ClaimName(layer.name(), &layer);
    if (layer.top_size() != 1) {
      Fail(layer, "has " + std::to_string(layer.top_size()) +
                      " tops; only single-output layers are supported");
    }
    def.name = layer.name();
    def.source_type = layer.type();
    for (const std::string& bottom : layer.bottom()) {
      auto it = producer_.find(bottom);
      if (it == producer_.end()) {
        Fail(layer, "reads blob '" + bottom + "', which no earlier layer produces");
      }
      def.inputs.push_back(it->second);
    }
    // In place (top == bottom) or not: from now on, blob `top` is this layer's output.
    producer_[layer.top(0)] = layer.name();
    def_.layers.push_back(std::move(def));
  }
  if (!have_input_) {
    throw Error(path_ + ": no network input (expected `input:` with `input_dim`/`input_shape`, " +
                "or a layer of type 'Input')");
  }
  try {
    InferShapes(def_, def_.input_shape);
  } catch (const Error& e) {
    throw Error(path_ + ": " + e.what());
  }
  return std::move(def_);
}

LayerDef Converter::ConvertLayer(const LayerParameter& layer) const {
  const std::string& type = layer.type();
  LayerDef def;
  if (type == "Convolution") {
    def.type = LayerType::kConvolution;
    def.params = Convolution(layer);
  } else if (type == "ReLU") {
    def.type = LayerType::kReLU;
    def.params = ReLUParams{layer.relu_param().negative_slope()};
  } else if (type == "Pooling") {
    def.type = LayerType::kPooling;
    def.params = Pooling(layer);
  } else if (type == "LRN") {
    const auto& p = layer.lrn_param();
    if (p.norm_region() != caffe_pb::LRNParameter::ACROSS_CHANNELS) {
      Fail(layer, "norm_region WITHIN_CHANNEL is unsupported (only ACROSS_CHANNELS)");
    }
    def.type = LayerType::kLRN;
    def.params = LRNParams{p.local_size(), p.alpha(), p.beta(), p.k()};
  } else if (type == "InnerProduct") {
    def = InnerProduct(layer);
  } else if (type == "Concat") {
    const auto& p = layer.concat_param();
    def.type = LayerType::kConcat;
    // concat_dim is the deprecated spelling of axis.
    const int64_t axis = p.has_axis() || !p.has_concat_dim() ? static_cast<int64_t>(p.axis())
                                                             : static_cast<int64_t>(p.concat_dim());
    def.params = ConcatParams{axis};
  } else if (type == "Eltwise") {
    const auto& p = layer.eltwise_param();
    if (p.operation() != caffe_pb::EltwiseParameter::SUM) {
      Fail(layer, "only operation SUM is supported, not " +
                      caffe_pb::EltwiseParameter::EltwiseOp_Name(p.operation()));
    }
    for (float c : p.coeff()) {
      if (c != 1.0f) Fail(layer, "SUM with coefficients other than 1 is unsupported");
    }
    def.type = LayerType::kAdd;
  } else if (type == "Dropout") {
    def.type = LayerType::kDropout;
  } else if (type == "Softmax") {
    def.type = LayerType::kSoftmax;
    def.params = SoftmaxParams{layer.softmax_param().axis(), false};
  } else if (type == "Flatten") {
    if (layer.flatten_param().end_axis() != -1) Fail(layer, "only end_axis -1 is supported");
    def.type = LayerType::kFlatten;
    def.params = FlattenParams{layer.flatten_param().axis()};
  } else if (type == "Reshape") {
    def.type = LayerType::kReshape;
    def.params = Reshape(layer);
  } else if (type == "BatchNorm") {
    const auto& p = layer.batch_norm_param();
    if (p.has_use_global_stats() && !p.use_global_stats()) {
      Fail(layer, "use_global_stats: false (batch statistics at inference) is unsupported");
    }
    def.type = LayerType::kChannelAffine;  // blobs come with the weights
  } else if (type == "Scale") {
    const auto& p = layer.scale_param();
    if (p.axis() != 1 || p.num_axes() != 1) {
      Fail(layer, "only axis 1 and num_axes 1 (one factor per channel) are supported");
    }
    def.type = LayerType::kChannelAffine;
  } else {
    throw Error(path_ + ": layer '" + layer.name() + "' has unsupported type '" + type + "'");
  }
  if (type == "Concat" || type == "Eltwise") {
    if (layer.bottom_size() < 1) Fail(layer, "expects at least one bottom");
  } else {
    ExpectBottoms(layer, 1);
  }
  return def;
}

// Caffe gives a spatial setting as 0 values (default), 1 (both axes) or 2 (height, width).
bool HeightWidth(const google::protobuf::RepeatedField<uint32_t>& values, int64_t fallback,
                 int64_t* h, int64_t* w) {
  if (values.size() > 2) return false;
  *h = values.empty() ? fallback : values[0];
  *w = values.empty() ? fallback : values[values.size() - 1];
  return true;
}

ConvolutionParams Converter::Convolution(const LayerParameter& layer) const {
  const auto& c = layer.convolution_param();
  ConvolutionParams p;
  if (c.num_output() == 0) Fail(layer, "convolution_param.num_output must be positive");
  if (c.axis() != 1) Fail(layer, "only axis 1 is supported");
  p.out_channels = c.num_output();
  p.groups = c.group();
  p.has_bias = c.bias_term();
  if (c.has_kernel_h() || c.has_kernel_w()) {
    if (!c.has_kernel_h() || !c.has_kernel_w() || c.kernel_size_size() > 0) {
      Fail(layer, "give kernel_size, or both kernel_h and kernel_w");
    }
    p.kernel_h = c.kernel_h();
    p.kernel_w = c.kernel_w();
  } else if (c.kernel_size_size() == 0 ||
             !HeightWidth(c.kernel_size(), 0, &p.kernel_h, &p.kernel_w)) {
    Fail(layer, "expects a 2-D kernel: kernel_size (1 or 2 values) or kernel_h and kernel_w");
  }
  if (c.has_pad_h() || c.has_pad_w()) {
    if (c.pad_size() > 0) Fail(layer, "give pad or pad_h/pad_w, not both");
    p.pad_top = p.pad_bottom = c.pad_h();
    p.pad_left = p.pad_right = c.pad_w();
  } else if (HeightWidth(c.pad(), 0, &p.pad_top, &p.pad_left)) {
    p.pad_bottom = p.pad_top;
    p.pad_right = p.pad_left;
  } else {
    Fail(layer, "pad has more than 2 values");
  }
  if (c.has_stride_h() || c.has_stride_w()) {
    if (!c.has_stride_h() || !c.has_stride_w() || c.stride_size() > 0) {
      Fail(layer, "give stride, or both stride_h and stride_w");
    }
    p.stride_h = c.stride_h();
    p.stride_w = c.stride_w();
  } else if (!HeightWidth(c.stride(), 1, &p.stride_h, &p.stride_w)) {
    Fail(layer, "stride has more than 2 values");
  }
  if (!HeightWidth(c.dilation(), 1, &p.dilation_h, &p.dilation_w)) {
    Fail(layer, "dilation has more than 2 values");
  }
  if (p.kernel_h <= 0 || p.kernel_w <= 0 || p.stride_h <= 0 || p.stride_w <= 0 ||
      p.dilation_h <= 0 || p.dilation_w <= 0 || p.groups <= 0) {
    Fail(layer, "kernel, stride, dilation and group must be positive");
  }
  return p;
}

PoolingParams Converter::Pooling(const LayerParameter& layer) const {
  const auto& c = layer.pooling_param();
  PoolingParams p;
  switch (c.pool()) {
    case caffe_pb::PoolingParameter::MAX:
      p.method = PoolMethod::kMax;
      break;
    case caffe_pb::PoolingParameter::AVE:
      p.method = PoolMethod::kAverage;
      p.divisor = PoolingParams::AverageDivisor::kCaffe;
      break;
    default:
      Fail(layer, "pool STOCHASTIC is unsupported (only MAX and AVE)");
  }
  // Caffe rounds the output size up unless told otherwise (round_mode appeared in 2018).
  p.ceil_mode = c.round_mode() == caffe_pb::PoolingParameter::CEIL;
  if (c.global_pooling()) {
    p.global = true;
    return p;
  }
  if (c.has_kernel_size() == (c.has_kernel_h() || c.has_kernel_w()) ||
      c.has_kernel_h() != c.has_kernel_w()) {
    Fail(layer, "give kernel_size, or both kernel_h and kernel_w (or global_pooling: true)");
  }
  p.kernel_h = c.has_kernel_size() ? c.kernel_size() : c.kernel_h();
  p.kernel_w = c.has_kernel_size() ? c.kernel_size() : c.kernel_w();
  p.pad_top = p.pad_bottom = c.has_pad_h() ? c.pad_h() : c.pad();
  p.pad_left = p.pad_right = c.has_pad_h() ? c.pad_w() : c.pad();
  p.stride_h = c.has_stride_h() ? c.stride_h() : c.stride();
  p.stride_w = c.has_stride_h() ? c.stride_w() : c.stride();
  if (p.kernel_h <= 0 || p.kernel_w <= 0 || p.stride_h <= 0 || p.stride_w <= 0) {
    Fail(layer, "kernel and stride must be positive");
  }
  if (p.pad_top >= p.kernel_h || p.pad_left >= p.kernel_w) {
    Fail(layer, "padding must be smaller than the kernel");
  }
  return p;
}

LayerDef Converter::InnerProduct(const LayerParameter& layer) const {
  const auto& c = layer.inner_product_param();
  if (c.num_output() == 0) Fail(layer, "inner_product_param.num_output must be positive");
  if (c.axis() != 1) Fail(layer, "only axis 1 is supported");
  if (c.transpose()) Fail(layer, "transpose: true is unsupported");
  LayerDef def;
  def.type = LayerType::kInnerProduct;
  def.params = InnerProductParams{static_cast<int64_t>(c.num_output()), c.bias_term()};
  return def;
}

ReshapeParams Converter::Reshape(const LayerParameter& layer) const {
  const auto& c = layer.reshape_param();
  if (c.axis() != 0 || c.num_axes() != -1) {
    Fail(layer, "only the full-shape form (axis 0, num_axes -1) is supported");
  }
  if (!c.has_shape() || c.shape().dim_size() == 0) Fail(layer, "reshape_param.shape is missing");
  return ReshapeParams{Shape(c.shape().dim().begin(), c.shape().dim().end())};
}

}  // namespace

std::map<std::string, const LayerParameter*> InferenceLayers(const NetParameter& net) {
  std::map<std::string, const LayerParameter*> layers;
  for (const LayerParameter& layer : net.layer()) {
    if (InInferenceNet(layer)) layers.emplace(layer.name(), &layer);
  }
  return layers;
}

NetworkDef ConvertNet(const NetParameter& net, const std::string& path) {
  return Converter(path).Convert(net);
}

}  // namespace caffe_io

NetworkDef ImportCaffePrototxt(const std::string& prototxt_path) {
  return caffe_io::ConvertNet(caffe_io::ReadPrototxt(prototxt_path), prototxt_path);
}

}  // namespace vprfilter
