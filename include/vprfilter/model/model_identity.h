#pragma once

// Which trained network a filter belongs to: the model files by base name and SHA-256. A filter
// calibrated for one set of weights is meaningless for another (channel j of relu2 is a different
// feature), so commands refuse a filter whose recorded weights differ from the loaded ones.

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/callbacks.h"
#include "vprfilter/filtering/feature_map_filter.h"
#include "vprfilter/model/model.h"

namespace vprfilter {

enum class ModelFileRole {
  kModel,    // the Caffe deploy.prototxt: architecture only
  kWeights,  // the file holding the trained weights: the .caffemodel, or the .onnx (holds both)
};
// "model" | "weights", as filter files record it.
const char* ToString(ModelFileRole role);
// The inverse; Error naming the text for any other.
ModelFileRole ModelFileRoleFromString(const std::string& text);

struct ModelFile {
  std::string file_name;  // base name, no folder ("hybridnet.caffemodel")
  std::string sha256;     // 64 lower-case hex digits
  ModelFileRole role = ModelFileRole::kWeights;
};

struct ModelIdentity {
  std::string name;  // Model::name (card name or model file stem), for messages only
  std::vector<ModelFile> files;
};

// SHA-256 of a file as lower-case hex, streamed (constant memory). Error naming the file.
std::string Sha256OfFile(const std::string& path);

// Hashes the files the model was loaded from: Caffe prototxt ("model") and .caffemodel
// ("weights"); ONNX file ("weights").
ModelIdentity IdentifyModel(const Model& model);

// {"name": ..., "files": [{"file_name": ..., "sha256": ..., "role": ...}, ...]}
nlohmann::json ModelIdentityToJson(const ModelIdentity& identity);
// The inverse; Error naming `where` and the key for a malformed object.
ModelIdentity ModelIdentityFromJson(const nlohmann::json& doc, const std::string& where);

// All files' SHA-256 joined ("model:<hex>|weights:<hex>"): what cached results depend on (a
// changed prototxt with the same weights is another network).
std::string ModelIdentityKey(const ModelIdentity& identity);

// The SHA-256 of the "weights" file, or "" when the identity has none.
std::string WeightsSha256(const ModelIdentity& identity);

// What to do with a filter calibrated for other weights.
struct FilterModelCheck {
  bool force = false;       // accept it, reporting a warning, instead of throwing
  WarningCallback warning;  // receives that warning
};

// A filter records the model it was calibrated for under the top-level key "model". If it does and
// its weights SHA-256 differs from `model`'s: Error naming both (and `filter_path`), or with
// `check.force` a warning to `check.warning`. A filter without "model" (hand-written, imported
// from MATLAB) is accepted as it is.
void CheckFilterMatchesModel(const FeatureMapFilter& filter, const ModelIdentity& model,
                             const FilterModelCheck& check, const std::string& filter_path = "");

// The same, hashing the model's files only when the filter records an identity (hashing large
// weights takes a noticeable fraction of a second).
void CheckFilterMatchesModel(const FeatureMapFilter& filter, const Model& model,
                             const FilterModelCheck& check, const std::string& filter_path = "");

}  // namespace vprfilter
