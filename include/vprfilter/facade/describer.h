#pragma once

// Describer: images in, place descriptors out. Opens a model (card, .onnx, or .prototxt +
// weights, with preprocessing overrides), an extraction layer and an optional feature-map filter,
// checks that they belong together, and describes image files, decoded images or raw pixel
// buffers. The same path `vprfilter describe` runs, so the results are identical.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "vprfilter/core/callbacks.h"
#include "vprfilter/core/tensor.h"
#include "vprfilter/descriptors/descriptor_cache.h"
#include "vprfilter/descriptors/pixel_descriptor.h"
#include "vprfilter/filtering/feature_map_filter.h"
#include "vprfilter/model/model.h"
#include "vprfilter/model/model_identity.h"

namespace vprfilter {

// Channel order of caller-supplied 8-bit pixels (decoded images and raw buffers). Image files are
// decoded by OpenCV and are always BGR.
enum class PixelFormat { kBGR, kRGB };
const char* PixelFormatName(PixelFormat format);             // "bgr" | "rgb"
PixelFormat PixelFormatFromString(const std::string& name);  // Error naming the value

// What a descriptor depends on: the model files, the preprocessing, the layer and the filter.
// Databases record it, and descriptors from two different identities must never be compared.
struct DescriptorIdentity {
  DescriptorKind descriptor = DescriptorKind::kCnn;  // what the descriptor is made of
  std::string model_name;                            // for messages only
  std::string model_key;                  // ModelIdentityKey: SHA-256 of every model file
  std::string preprocessing;              // PreprocessOptions::Describe()
  std::string layer;                      // extraction layer
  std::string filter_layer;               // empty: no filter
  std::vector<int64_t> removed_channels;  // ascending
  std::vector<float> channel_weights;     // a soft filter's weights (empty: a hard filter)
  int64_t dim = 0;                        // descriptor length
  // NetworkOptions::precision of the forward pass (bf16 descriptors differ from f32 ones).
  ComputePrecision precision = ComputePrecision::kFloat32;

  // "" when equal, else a sentence naming the first differing field and both values.
  std::string Difference(const DescriptorIdentity& other) const;
  // Whether anything is recorded (a database made from bare descriptors has no identity).
  bool empty() const { return model_key.empty() && layer.empty(); }
};
// The message for descriptors of identity `actual` used with `recorded`, which `what` (e.g.
// "place database map.vpr") records: "" when they are equal, else a sentence naming the first
// differing field and both values (or that `what` records no identity).
std::string IdentityMismatch(const std::string& what, const DescriptorIdentity& recorded,
                             const DescriptorIdentity& actual);
nlohmann::json DescriptorIdentityToJson(const DescriptorIdentity& identity);
// Error naming `where` and the key for a malformed object.
DescriptorIdentity DescriptorIdentityFromJson(const nlohmann::json& doc, const std::string& where);

struct DescriberOptions {
  // The network and its preprocessing; `model.model` is required. For a card the other fields
  // override the card's values (see model/model.h).
  ModelSource model;
  // Extraction layer E whose output becomes the descriptor (required; see `vprfilter info`).
  std::string layer;
  // Feature-map filter JSON file applied while describing. Empty: no filter, unless `filter` is
  // set. At most one of the two.
  std::string filter_path;
  // A filter given in memory instead of a file.
  std::optional<FeatureMapFilter> filter;
  // Use a filter whose recorded model weights differ from the loaded ones (a warning instead of
  // an error).
  bool force = false;
  // Images per forward pass.
  int batch_size = 16;
  // Threads of the forward pass, applied to this Describer's own calls only. 0 = all cores.
  int num_threads = 0;
  // NetworkOptions::precision of the forward pass. bf16 descriptors are another identity
  // (DescriptorIdentity::precision): databases and the cache keep them apart from f32 ones.
  ComputePrecision precision = ComputePrecision::kFloat32;
  // Descriptor cache for DescribeFiles (see descriptors/descriptor_cache.h).
  DescriptorCacheOptions cache;
  // Receives warnings (filter used with `force`, ignored cache entries).
  WarningCallback warning;
  // The identity the descriptors must have, e.g. a place database's when it is opened with model
  // files that moved (Localizer::Open). Checked as soon as the model is loaded, so that another
  // model is reported as another model (not as a missing layer), and again once the layer and
  // filter are known; the Error names the differing field and `required_by` (e.g. the database
  // file). Empty: no requirement.
  std::optional<DescriptorIdentity> required_identity;
  std::string required_by;

  // Error naming the field for a missing model or layer, batch_size < 1, num_threads < 0, or
  // both filter_path and filter given.
  void Check() const;
};

// Describes images with one network, layer and filter. Thread-safe: calls from several threads
// are serialised on the network (one forward pass at a time, each using num_threads threads).
class Describer {
 public:
  // Loads the model and the filter and checks them: the layer exists, the filter's recorded model
  // identity matches (unless `force`), its channels exist, and its layer is the extraction layer
  // or comes before it. Error naming the field or file otherwise.
  explicit Describer(DescriberOptions options);
  ~Describer();
  Describer(Describer&&) noexcept;
  Describer& operator=(Describer&&) noexcept;

  int64_t dim() const;  // descriptor length D
  const std::string& layer() const;
  const DescriberOptions& options() const;
  const std::optional<FeatureMapFilter>& filter() const;
  const PreprocessOptions& preprocessing() const;
  const std::string& model_name() const;
  const std::vector<std::string>& model_files() const;  // model and weights files as loaded
  // Model files by name and SHA-256 (hashed on first use, then kept).
  const ModelIdentity& model_identity() const;
  const DescriptorIdentity& identity() const;

  // N x D descriptors of image files, in order (decoded with OpenCV; uses the cache). `progress`
  // receives the number of images done after every batch. Bitwise what `vprfilter describe`
  // writes with the same batch size; another batch size may change the last bits, because oneDNN
  // picks its kernels per batch size (so may the order of the float sums).
  Tensor DescribeFiles(const std::vector<std::string>& paths,
                       const ProgressCallback& progress = {}) const;
  // N x D descriptors of decoded 8-bit images (1, 3 or 4 channels; 3-channel images in `format`).
  // A BGR image equal to what cv::imread returns for a file gives exactly that file's descriptor.
  Tensor DescribeImages(const std::vector<cv::Mat>& images, PixelFormat format = PixelFormat::kBGR,
                        const ProgressCallback& progress = {}) const;
  // A raw interleaved buffer of `count` images, each height x width x 3 uint8 in `format`, row
  // after row (N x H x W x 3, C order). Writes count x dim() floats to `out`.
  void DescribePixels(const uint8_t* pixels, int64_t count, int64_t height, int64_t width,
                      PixelFormat format, float* out, const ProgressCallback& progress = {}) const;

  // How to open the same Describer again (model files, resolved preprocessing, layer, filter):
  // stored in database files so that `localize` needs only the database.
  nlohmann::json ToJson() const;
  // The inverse; `where` names the source in errors.
  static DescriberOptions OptionsFromJson(const nlohmann::json& doc, const std::string& where);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vprfilter
