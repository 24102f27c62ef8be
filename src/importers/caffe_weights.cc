// Caffe weights: reading a .caffemodel into a NetworkDef, writing one, and mean files.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <numeric>
#include <string>
#include <vector>

#include "importers/caffe_net.h"
#include "importers/caffe_proto_io.h"
#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/importers/caffe_importer.h"

namespace vprfilter {
namespace {

using caffe_pb::BlobProto;
using caffe_pb::LayerParameter;
using BlobList = google::protobuf::RepeatedPtrField<BlobProto>;

constexpr float kDefaultBatchNormEps = 1e-5f;  // Caffe's BatchNormParameter.eps default

bool IsLearned(const LayerDef& layer) {
  return layer.type == LayerType::kConvolution || layer.type == LayerType::kInnerProduct ||
         layer.type == LayerType::kChannelAffine;
}

// What a learned layer's blobs in the .caffemodel must look like, in Caffe's order, and the IR
// shape each one is stored with.
struct ExpectedBlob {
  const char* role;
  Shape shape;
};

std::vector<ExpectedBlob> ExpectedBlobs(const LayerDef& layer, const LayerParameter& proto,
                                        const Shape& in) {
  const int64_t channels = in.size() > 1 ? in[1] : 0;
  switch (layer.type) {
    case LayerType::kConvolution: {
      const auto& p = std::get<ConvolutionParams>(layer.params);
      std::vector<ExpectedBlob> blobs = {
          {"weights", {p.out_channels, channels / p.groups, p.kernel_h, p.kernel_w}}};
      if (p.has_bias) blobs.push_back({"bias", {p.out_channels}});
      return blobs;
    }
    case LayerType::kInnerProduct: {
      const int64_t outputs = proto.inner_product_param().num_output();
      const int64_t inputs =
          std::accumulate(in.begin() + 1, in.end(), int64_t{1}, std::multiplies<int64_t>());
      std::vector<ExpectedBlob> blobs = {{"weights", {outputs, inputs}}};
      if (proto.inner_product_param().bias_term()) blobs.push_back({"bias", {outputs}});
      return blobs;
    }
    default:  // kChannelAffine
      if (proto.type() == "BatchNorm") {
        return {{"mean", {channels}}, {"variance", {channels}}, {"moving average factor", {1}}};
      }
      if (proto.scale_param().bias_term()) return {{"scale", {channels}}, {"bias", {channels}}};
      return {{"scale", {channels}}};
  }
}

// Caffe's inference BatchNorm as y = scale * x + shift. The stored statistics are sums that the
// moving average factor f normalises; Caffe multiplies them by 1/f, or by 0 when f is 0.
void BatchNormToAffine(const std::vector<Tensor>& stats, float eps, LayerDef* layer) {
  const float f = stats[2].values()[0];
  const double factor = f == 0.0f ? 0.0 : 1.0 / f;
  const int64_t channels = stats[0].size();
  Tensor scale({channels}), shift({channels});
  for (int64_t c = 0; c < channels; ++c) {
    const double mean = stats[0].values()[c] * factor;
    const double variance = stats[1].values()[c] * factor + eps;
    if (!(variance > 0.0)) {
      throw Error("layer '" + layer->name + "' (BatchNorm): variance + eps of channel " +
                  std::to_string(c) + " is not positive");
    }
    const double s = 1.0 / std::sqrt(variance);
    scale.values()[c] = static_cast<float>(s);
    shift.values()[c] = static_cast<float>(-mean * s);
  }
  layer->blobs = {std::move(scale), std::move(shift)};
}

std::string ShapeOrEmpty(const Shape& shape) {
  return shape.empty() ? "scalar" : ShapeToString(shape);
}

// "2 (weights 96x3x7x7, bias 96)".
std::string Describe(const std::vector<ExpectedBlob>& blobs) {
  std::string text = std::to_string(blobs.size()) + " (";
  for (size_t i = 0; i < blobs.size(); ++i) {
    text += (i ? ", " : "") + std::string(blobs[i].role) + " " + ShapeToString(blobs[i].shape);
  }
  return text + ")";
}

}  // namespace

NetworkDef ImportCaffe(const std::string& prototxt_path, const std::string& caffemodel_path) {
  const caffe_pb::NetParameter net = caffe_io::ReadPrototxt(prototxt_path);
  NetworkDef def = caffe_io::ConvertNet(net, prototxt_path);
  def.source_files.push_back(caffemodel_path);
  const auto protos = caffe_io::InferenceLayers(net);

  caffe_pb::NetParameter model;
  caffe_io::ReadBinaryProto(caffemodel_path, "Caffe model", &model);
  // Blobs by layer name; a V1 (`layers`) model is only consulted for names not in `layer`.
  std::map<std::string, const BlobList*> stored;
  for (const auto& layer : model.layer()) stored.emplace(layer.name(), &layer.blobs());
  for (const auto& layer : model.layers()) stored.emplace(layer.name(), &layer.blobs());

  const std::vector<Shape> shapes = InferShapes(def, def.input_shape);
  std::map<std::string, size_t> shape_of = {{def.input_name, 0}};
  for (size_t i = 0; i < def.layers.size(); ++i) shape_of[def.layers[i].name] = i + 1;

  for (LayerDef& layer : def.layers) {
    if (!IsLearned(layer)) continue;
    const LayerParameter& proto = *protos.at(layer.name);
    const auto expected = ExpectedBlobs(layer, proto, shapes[shape_of.at(layer.inputs[0])]);
    const std::string where =
        caffemodel_path + ": layer '" + layer.name + "' (" + layer.source_type + ")";
    auto it = stored.find(layer.name);
    const int found = it == stored.end() ? 0 : it->second->size();
    if (found != static_cast<int>(expected.size())) {
      throw Error(where + " has " + std::to_string(found) + " blobs in the file, expected " +
                  Describe(expected));
    }
    std::vector<Tensor> blobs;
    for (size_t j = 0; j < expected.size(); ++j) {
      const BlobProto& blob = it->second->Get(static_cast<int>(j));
      const std::string which =
          where + ": blob " + std::to_string(j) + " (" + expected[j].role + ")";
      const int64_t want = NumElements(expected[j].shape);  // checked by InferShapes
      // The declared shape is the file's word only: checked (overflow, sign) before it is compared.
      const Shape declared = caffe_io::BlobShapeOf(blob);
      const int64_t declared_count = CheckedNumElements(declared, which + " declared");
      const int64_t held = caffe_io::BlobValueCount(blob);
      if (held != want || declared_count != want) {
        throw Error(which + " has " + std::to_string(held) + " values of shape " +
                    ShapeOrEmpty(declared) + ", expected " + std::to_string(want) + " (" +
                    ShapeToString(expected[j].shape) + ")");
      }
      blobs.emplace_back(expected[j].shape, caffe_io::BlobValues(blob));
    }
    if (proto.type() == "BatchNorm") {
      try {
        BatchNormToAffine(blobs, proto.batch_norm_param().eps(), &layer);
      } catch (const Error& e) {
        throw Error(caffemodel_path + ": " + e.what());
      }
    } else if (layer.type == LayerType::kChannelAffine && blobs.size() == 1) {
      blobs.emplace_back(Shape{blobs[0].size()}, 0.0f);  // Scale without bias: shift 0
      layer.blobs = std::move(blobs);
    } else {
      layer.blobs = std::move(blobs);
    }
  }
  return def;
}

void WriteCaffeModel(const NetworkDef& def, const std::string& caffemodel_path) {
  // Scale's bias_term and BatchNorm's eps are not in the IR: take them from the prototxt the
  // NetworkDef came from, so that the written model matches it exactly.
  caffe_pb::NetParameter net;
  std::map<std::string, const LayerParameter*> protos;
  if (def.source_format == ModelFormat::kCaffe && !def.source_files.empty() &&
      std::filesystem::is_regular_file(def.source_files[0])) {
    net = caffe_io::ReadPrototxt(def.source_files[0]);
    protos = caffe_io::InferenceLayers(net);
  }

  caffe_pb::NetParameter out;
  out.set_name(def.name);
  for (const LayerDef& layer : def.layers) {
    if (!IsLearned(layer)) continue;
    const std::string where =
        caffemodel_path + ": layer '" + layer.name + "' (" + layer.source_type + ")";
    if (layer.blobs.empty() || layer.blobs[0].empty()) {
      throw Error(where +
                  " has no weights to write (import a .caffemodel or call "
                  "FillRandomWeights first)");
    }
    auto proto_it = protos.find(layer.name);
    const LayerParameter* proto = proto_it == protos.end() ? nullptr : proto_it->second;
    LayerParameter* written = out.add_layer();
    written->set_name(layer.name);
    if (layer.type == LayerType::kConvolution &&
        layer.blobs.size() != (std::get<ConvolutionParams>(layer.params).has_bias ? 2u : 1u)) {
      throw Error(where + " has " + std::to_string(layer.blobs.size()) +
                  " blobs, which does not match its bias setting");
    }
    if (layer.type == LayerType::kChannelAffine && layer.blobs.size() != 2) {
      throw Error(where + " has " + std::to_string(layer.blobs.size()) +
                  " blobs, expected 2 (scale, shift)");
    }
    if (layer.type != LayerType::kChannelAffine) {
      written->set_type(layer.type == LayerType::kConvolution ? "Convolution" : "InnerProduct");
      for (const Tensor& blob : layer.blobs) caffe_io::TensorToBlob(blob, written->add_blobs());
      continue;
    }
    const Tensor& scale = layer.blobs.at(0);
    const Tensor& shift = layer.blobs.at(1);
    if (layer.source_type == "BatchNorm") {
      // mean, variance and factor 1 such that 1/sqrt(variance + eps) = scale and
      // -mean * scale = shift; possible only for a positive scale.
      const double eps = proto ? proto->batch_norm_param().eps() : kDefaultBatchNormEps;
      Tensor mean(scale.shape()), variance(scale.shape());
      for (int64_t c = 0; c < scale.size(); ++c) {
        const double s = scale.values()[c];
        const double v = 1.0 / (s * s) - eps;
        if (!(s > 0.0) || !(v >= 0.0)) {
          throw Error(where + ": channel " + std::to_string(c) + " has scale " + std::to_string(s) +
                      ", which a BatchNorm layer (eps " + std::to_string(eps) + ") cannot express");
        }
        mean.values()[c] = static_cast<float>(-shift.values()[c] / s);
        variance.values()[c] = static_cast<float>(v);
      }
      written->set_type("BatchNorm");
      caffe_io::TensorToBlob(mean, written->add_blobs());
      caffe_io::TensorToBlob(variance, written->add_blobs());
      caffe_io::TensorToBlob(Tensor({1}, 1.0f), written->add_blobs());
      continue;
    }
    // A Scale layer. Without the prototxt, write the bias: a matching prototxt then needs
    // `bias_term: true`.
    const bool bias = proto ? proto->scale_param().bias_term() : true;
    if (!bias && std::any_of(shift.values().begin(), shift.values().end(),
                             [](float v) { return v != 0.0f; })) {
      throw Error(where + " has a non-zero shift, but its prototxt says bias_term: false");
    }
    written->set_type("Scale");
    caffe_io::TensorToBlob(scale, written->add_blobs());
    if (bias) caffe_io::TensorToBlob(shift, written->add_blobs());
  }

  AtomicFileWriter writer(caffemodel_path);
  if (!out.SerializeToOstream(&writer.stream())) {
    throw Error("cannot write Caffe model " + caffemodel_path +
                " (serialization failed; models over 2 GiB cannot be written)");
  }
  writer.Commit();
}

std::vector<float> ReadBinaryprotoChannelMeans(const std::string& path) {
  caffe_pb::BlobProto blob;
  caffe_io::ReadBinaryProto(path, "Caffe mean file", &blob);
  Shape shape = caffe_io::BlobShapeOf(blob);
  if (shape.size() == 4 && shape[0] == 1) shape.erase(shape.begin());
  if (shape.size() != 3 || CheckedNumElements(shape, "Caffe mean file " + path) <= 0) {
    throw Error("Caffe mean file " + path + " holds a blob of shape " + ShapeOrEmpty(shape) +
                ", expected C x H x W or 1 x C x H x W");
  }
  if (caffe_io::BlobValueCount(blob) != NumElements(shape)) {
    throw Error("Caffe mean file " + path + " holds " +
                std::to_string(caffe_io::BlobValueCount(blob)) + " values for shape " +
                ShapeToString(shape));
  }
  const std::vector<float> values = caffe_io::BlobValues(blob);
  const int64_t plane = shape[1] * shape[2];
  std::vector<float> means(shape[0]);
  for (int64_t c = 0; c < shape[0]; ++c) {
    double sum = 0.0;  // a float sum would lose digits over 256 x 256 values
    for (int64_t i = 0; i < plane; ++i) sum += values[c * plane + i];
    means[c] = static_cast<float>(sum / plane);
  }
  return means;
}

}  // namespace vprfilter
