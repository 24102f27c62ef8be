#include "vprfilter/model/model.h"

#include <filesystem>

#include "vprfilter/core/error.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/importers/onnx_importer.h"
#include "vprfilter/model/model_card.h"

namespace vprfilter {
namespace {

// Images become N x C x H x W batches; a model with another input runs only as a Network.
void RequireImageInput(const NetworkDef& def, const std::string& model) {
  if (def.input_shape.size() != 4) {
    throw Error("model input '" + def.input_name + "' of " + model + " is " +
                ShapeToString(def.input_shape) + "; an image model takes N x C x H x W");
  }
}

std::string Extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

void RequireFile(const std::string& path, const std::string& what) {
  if (!std::filesystem::is_regular_file(path)) {
    throw Error(what + " '" + path + "' does not exist or is not a file");
  }
}

void ApplyOverrides(const ModelSource& source, PreprocessOptions& p) {
  if (source.width) p.width = *source.width;
  if (source.height) p.height = *source.height;
  if (source.channel_order) p.channel_order = *source.channel_order;
  if (source.mean) p.mean = *source.mean;
  if (source.scale) p.scale = *source.scale;
  if (source.std) p.std = *source.std;
  if (source.resize) p.resize = *source.resize;
  if (source.crop) p.crop = *source.crop;
  if (source.fast_decode) p.fast_decode = *source.fast_decode;
}

}  // namespace

Model LoadModel(const ModelSource& source, const NetworkOptions& options) {
  if (source.model.empty()) throw Error("ModelSource::model is required");
  Model model;
  NetworkDef def;
  PreprocessOptions preprocessing;
  if (IsModelCard(source.model)) {
    const ModelCard card = ReadModelCard(source.model);
    model.name = card.name;
    preprocessing = card.preprocessing;
    model.token_layout = card.token_layout;
    if (card.format == ModelFormat::kCaffe) {
      const std::string weights = ResolveWeights(card, source.weights);
      def = ImportCaffe(card.model_path, weights);
      model.files = {card.model_path, weights};
    } else {
      if (!source.weights.empty()) throw Error("ModelSource::weights is only for Caffe models");
      def = ImportOnnx(card.model_path);
      model.files = {card.model_path};
    }
  } else {
    RequireFile(source.model, "ModelSource::model");
    model.name = std::filesystem::path(source.model).stem().string();
    const std::string ext = Extension(source.model);
    if (ext == ".onnx") {
      if (!source.weights.empty()) throw Error("ModelSource::weights is only for Caffe models");
      def = ImportOnnx(source.model);
      preprocessing.channel_order = ChannelOrder::kRGB;
      model.files = {source.model};
    } else if (ext == ".prototxt") {
      if (source.weights.empty()) {
        throw Error("ModelSource::model " + source.model +
                    " is a Caffe prototxt: give its weights (FILE.caffemodel) in "
                    "ModelSource::weights");
      }
      RequireFile(source.weights, "ModelSource::weights");
      def = ImportCaffe(source.model, source.weights);
      preprocessing.channel_order = ChannelOrder::kBGR;
      model.files = {source.model, source.weights};
    } else {
      throw Error("ModelSource::model " + source.model +
                  ": expected a model card (.json), an ONNX model (.onnx) or a Caffe "
                  "deploy.prototxt (.prototxt)");
    }
    RequireImageInput(def, source.model);
    preprocessing.height = static_cast<int>(def.input_shape.at(2));
    preprocessing.width = static_cast<int>(def.input_shape.at(3));
  }
  ApplyOverrides(source, preprocessing);
  RequireImageInput(def, source.model);
  if (def.input_shape.at(1) != 3) {
    throw Error("model input '" + def.input_name + "' has " + std::to_string(def.input_shape[1]) +
                " channels; images give 3");
  }
  // The network is built for the preprocessing's size (a model file may declare another).
  def.input_shape[2] = preprocessing.height;
  def.input_shape[3] = preprocessing.width;
  if (preprocessing.mean.size() != 3 || preprocessing.std.size() != 3) {
    throw Error("the preprocessing mean and std need 3 values each (one per input channel), got " +
                std::to_string(preprocessing.mean.size()) + " and " +
                std::to_string(preprocessing.std.size()) +
                " (ModelSource::mean, ModelSource::std or the model card's)");
  }
  if (source.token_layout) {
    try {
      source.token_layout->Check();
    } catch (const Error& e) {
      throw Error(std::string("ModelSource::token_layout: ") + e.what());
    }
    model.token_layout = *source.token_layout;
  }
  model.network = std::make_unique<Network>(std::move(def), options);
  model.preprocessing = preprocessing;
  return model;
}

}  // namespace vprfilter
