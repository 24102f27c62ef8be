#pragma once

#include <string>

#include "vprfilter/network/network_def.h"
#include "vprfilter/network/token_layout.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {

// A model card: one small JSON file naming a network's files and its preprocessing, so that a
// command needs one --model argument. The format is documented in docs/model_card.md; the cards
// shipped with the toolkit are in models/.
struct ModelCard {
  std::string name;
  ModelFormat format = ModelFormat::kCaffe;
  std::string model_path;    // .prototxt or .onnx, resolved (absolute or relative to the cwd)
  std::string weights_path;  // .caffemodel; empty for ONNX and for "weights": null
  std::string weights_hint;  // where to obtain the weights when the user must supply them
  PreprocessOptions preprocessing;
  // "token_layout" (optional): how a vision transformer's token tensors map onto the patch grid;
  // absent = not a token model (TokenLayout{}).
  TokenLayout token_layout{};
  std::string notes;
  std::string card_path;  // the card file itself
};

// Reads and validates a model card: every key is checked for type and range, unknown keys are an
// Error naming the key, and the model, weights and mean files must exist (Error naming the card
// and the missing file). Paths expand "${VPRFILTER_SHARED}" (see core/paths.h) and relative ones
// resolve against the card's folder. A "mean" given as a file is reduced to per-channel means.
ModelCard ReadModelCard(const std::string& path);

// True if `path` names a model card (extension .json, any case) rather than a model file.
bool IsModelCard(const std::string& path);

// The weights file to load: `override_path` (ModelSource::weights) if non-empty, else the card's.
// Error naming the card, with its weights_hint, when a Caffe card has no weights and none was
// given, or when the chosen file does not exist. For ONNX cards (weights inside the model file)
// returns "" and an override is an Error.
std::string ResolveWeights(const ModelCard& card, const std::string& override_path);

}  // namespace vprfilter
