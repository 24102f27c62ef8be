#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "vprfilter/network/network.h"
#include "vprfilter/network/token_layout.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {

// What the user named: a model card (.json), an ONNX file, or a Caffe prototxt with its weights,
// plus optional preprocessing settings. For a card the settings override the card's values; for a
// bare model file they complete the defaults of method.md section 1 (input size from the model,
// mean 0, scale 1, std 1, BGR for Caffe, RGB for ONNX, lanczos resize, no crop).
struct ModelSource {
  std::string model;    // .json card, .onnx, or .prototxt
  std::string weights;  // .caffemodel (required for a bare .prototxt; overrides a card's)
  std::optional<int> width, height;
  std::optional<ChannelOrder> channel_order;
  std::optional<std::vector<float>> mean;  // per channel, network input order
  std::optional<float> scale;
  std::optional<std::vector<float>> std;
  std::optional<ResizeMethod> resize;
  std::optional<Crop> crop;
  std::optional<bool> fast_decode;  // PreprocessOptions::fast_decode (default false)
  // How a vision transformer's tokens are laid out; overrides a card's "token_layout" and is the
  // only way to give one for a bare model file (default: none, not a token model).
  std::optional<TokenLayout> token_layout{};
};

struct Model {
  std::string name;                // card name or model file stem
  std::vector<std::string> files;  // model and weights files as loaded
  std::unique_ptr<Network> network;
  PreprocessOptions preprocessing;
  // The card's "token_layout" or ModelSource::token_layout; TokenLayout{} for a CNN. What the
  // descriptor (patch grid) and the filter (prefix tokens) of a token layer need.
  TokenLayout token_layout{};
};

// Loads the network and resolves its preprocessing. Errors name the file or the ModelSource field
// at fault.
Model LoadModel(const ModelSource& source, const NetworkOptions& options = {});

}  // namespace vprfilter
