#include "vprfilter/facade/describer.h"

#include <omp.h>

#include <algorithm>
#include <filesystem>
#include <mutex>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <opencv2/imgproc.hpp>

#include "vprfilter/core/error.h"
#include "vprfilter/descriptors/descriptor.h"
#include "vprfilter/descriptors/image_describer.h"

namespace vprfilter {

const char* PixelFormatName(PixelFormat format) {
  return format == PixelFormat::kRGB ? "rgb" : "bgr";
}

PixelFormat PixelFormatFromString(const std::string& name) {
  return ChannelOrderFromString(name, "pixel format") == ChannelOrder::kRGB ? PixelFormat::kRGB
                                                                            : PixelFormat::kBGR;
}

void DescriberOptions::Check() const {
  if (model.model.empty())
    throw Error("DescriberOptions::model.model (the model file) is required");
  if (layer.empty()) throw Error("DescriberOptions::layer (the extraction layer) is required");
  if (batch_size < 1) {
    throw Error("DescriberOptions::batch_size must be >= 1, got " + std::to_string(batch_size));
  }
  if (num_threads < 0) {
    throw Error("DescriberOptions::num_threads must be >= 0 (0 = all cores), got " +
                std::to_string(num_threads));
  }
  if (!filter_path.empty() && filter) {
    throw Error("DescriberOptions: give filter_path or filter, not both");
  }
}

std::string DescriptorIdentity::Difference(const DescriptorIdentity& other) const {
  if (descriptor != other.descriptor) {
    return fmt::format("descriptor: {} vs {}", ToString(descriptor), ToString(other.descriptor));
  }
  if (model_key != other.model_key) {
    return fmt::format("model: '{}' ({}) vs '{}' ({})", model_name, model_key, other.model_name,
                       other.model_key);
  }
  if (preprocessing != other.preprocessing) {
    return fmt::format("preprocessing: '{}' vs '{}'", preprocessing, other.preprocessing);
  }
  if (layer != other.layer) return fmt::format("layer: '{}' vs '{}'", layer, other.layer);
  if (filter_layer != other.filter_layer || removed_channels != other.removed_channels ||
      channel_weights != other.channel_weights) {
    const auto text = [](const DescriptorIdentity& i) {
      if (i.filter_layer.empty()) return std::string("no filter");
      return fmt::format("{} maps of {} removed{}", i.removed_channels.size(), i.filter_layer,
                         i.channel_weights.empty() ? "" : ", the others weighted (soft filter)");
    };
    return fmt::format("filter: {} vs {}", text(*this), text(other));
  }
  if (dim != other.dim) return fmt::format("descriptor length: {} vs {}", dim, other.dim);
  if (precision != other.precision) {
    return fmt::format("precision: {} vs {}", ToString(precision), ToString(other.precision));
  }
  return "";
}

std::string IdentityMismatch(const std::string& what, const DescriptorIdentity& recorded,
                             const DescriptorIdentity& actual) {
  if (recorded.empty()) {
    return what +
           " records no descriptor identity (it was made from descriptors of unknown origin), "
           "so these descriptors cannot be checked against it: make it with the describer (e.g. "
           "PlaceDatabase(describer), `vprfilter build-database`)";
  }
  const std::string difference = recorded.Difference(actual);
  if (difference.empty()) return "";
  return what + " was built with another describer than this one (" + difference +
         "): use the describer it was built with, or rebuild it with this one";
}

nlohmann::json DescriptorIdentityToJson(const DescriptorIdentity& i) {
  nlohmann::json doc = {{"descriptor", ToString(i.descriptor)},
                        {"model_name", i.model_name},
                        {"model_key", i.model_key},
                        {"preprocessing", i.preprocessing},
                        {"layer", i.layer},
                        {"filter_layer", i.filter_layer},
                        {"removed_channels", i.removed_channels},
                        {"dim", i.dim}};
  // Only when set: files of hard filters stay as they were before soft filters existed.
  if (!i.channel_weights.empty()) doc["channel_weights"] = i.channel_weights;
  // Only when not f32: files of f32 descriptors stay as they were before precision existed.
  if (i.precision != ComputePrecision::kFloat32) doc["precision"] = ToString(i.precision);
  return doc;
}

DescriptorIdentity DescriptorIdentityFromJson(const nlohmann::json& doc, const std::string& where) {
  if (!doc.is_object()) throw Error(where + ": the descriptor identity must be an object");
  DescriptorIdentity i;
  try {
    // Files written before the key existed hold CNN descriptors.
    if (doc.contains("descriptor")) {
      i.descriptor = DescriptorKindFromString(doc.at("descriptor").get<std::string>());
    }
    i.model_name = doc.at("model_name").get<std::string>();
    i.model_key = doc.at("model_key").get<std::string>();
    i.preprocessing = doc.at("preprocessing").get<std::string>();
    i.layer = doc.at("layer").get<std::string>();
    i.filter_layer = doc.at("filter_layer").get<std::string>();
    i.removed_channels = doc.at("removed_channels").get<std::vector<int64_t>>();
    i.dim = doc.at("dim").get<int64_t>();
    if (doc.contains("channel_weights")) {
      i.channel_weights = doc.at("channel_weights").get<std::vector<float>>();
    }
    if (doc.contains("precision")) {
      i.precision = ComputePrecisionFromString(doc.at("precision").get<std::string>());
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": malformed descriptor identity (" + e.what() + ")");
  } catch (const Error& e) {
    throw Error(where + ": malformed descriptor identity (" + e.what() + ")");
  }
  return i;
}

namespace {

// Applies a thread count to this library's own OpenMP loops only (a num_threads clause), never
// to the process.
int LoopThreads(int requested) { return requested > 0 ? requested : omp_get_max_threads(); }

std::string RequiredBy(const DescriberOptions& o) {
  return o.required_by.empty() ? "DescriberOptions::required_identity" : o.required_by;
}

}  // namespace

struct Describer::Impl {
  DescriberOptions options;
  Model model;
  std::optional<FeatureMapFilter> filter;
  DescribeImagesOptions describe;
  int64_t dim = 0;
  TokenGrid grid;  // the extraction layer's patch grid (token layers only)
  // Network plans are not safe for concurrent use: one forward pass at a time.
  mutable std::mutex network_mutex;
  mutable std::once_flag identity_once;
  mutable ModelIdentity model_identity;
  mutable DescriptorIdentity identity;
  bool model_hashed = false;  // model_identity computed already (required_identity)

  void ComputeIdentity() const {
    std::call_once(identity_once, [this] {
      if (!model_hashed) model_identity = IdentifyModel(model);
      identity.model_name = model.name;
      identity.model_key = ModelIdentityKey(model_identity);
      identity.preprocessing = model.preprocessing.Describe();
      identity.layer = options.layer;
      if (filter && (!filter->removed_channels.empty() || !filter->channel_weights.empty())) {
        identity.filter_layer = filter->filter_layer;
        identity.removed_channels = filter->removed_channels;
        std::sort(identity.removed_channels.begin(), identity.removed_channels.end());
        identity.channel_weights = filter->channel_weights;
      }
      identity.dim = dim;
      identity.precision = options.precision;
    });
  }

  // Preprocesses `images` (already BGR or grey/BGRA) into one batch, in parallel.
  Tensor Preprocess(const std::vector<cv::Mat>& images, size_t start, size_t end) const {
    const PreprocessOptions& p = model.preprocessing;
    const int64_t n = static_cast<int64_t>(end - start);
    Tensor batch({n, 3, p.height, p.width});
    const size_t per_image = static_cast<size_t>(3) * p.height * p.width;
    std::vector<std::string> errors(n);
#pragma omp parallel for schedule(dynamic, 1) num_threads(LoopThreads(options.num_threads))
    for (int64_t i = 0; i < n; ++i) {
      try {
        PreprocessImage(images[start + i], p, batch.data() + i * per_image);
      } catch (const std::exception& e) {
        errors[i] = e.what();
      }
    }
    for (int64_t i = 0; i < n; ++i) {
      if (!errors[i].empty()) {
        throw Error("image " + std::to_string(start + i) + ": " + errors[i]);
      }
    }
    return batch;
  }

  // Describes decoded BGR (or grey/BGRA) images into `out` (images.size() x dim floats).
  void DescribeDecoded(const std::vector<cv::Mat>& images, float* out,
                       const ProgressCallback& progress) const {
    std::lock_guard<std::mutex> lock(network_mutex);
    std::vector<Tensor> outputs;
    for (size_t start = 0; start < images.size(); start += options.batch_size) {
      const size_t end = std::min(images.size(), start + options.batch_size);
      const Tensor pixels = Preprocess(images, start, end);
      model.network->ForwardInto(pixels, {options.layer}, outputs, describe.zeroings);
      ComputeDescriptorsInto(outputs[0], out + start * dim, grid);
      if (progress) progress(end);
    }
  }
};

Describer::Describer(DescriberOptions options) : impl_(std::make_unique<Impl>()) {
  options.Check();
  Impl& s = *impl_;
  s.options = std::move(options);
  const DescriberOptions& o = s.options;
  s.model = LoadModel(o.model, NetworkOptions{o.num_threads, o.precision});
  if (o.required_identity) {
    // The model first: with another model the layer or filter checks below would fail first,
    // with a message that does not say what is wrong.
    s.model_identity = IdentifyModel(s.model);
    s.model_hashed = true;
    DescriptorIdentity loaded = *o.required_identity;
    loaded.descriptor = DescriptorKind::kCnn;
    loaded.model_name = s.model.name;
    loaded.model_key = ModelIdentityKey(s.model_identity);
    loaded.preprocessing = s.model.preprocessing.Describe();
    const std::string mismatch = IdentityMismatch(RequiredBy(o), *o.required_identity, loaded);
    if (!mismatch.empty()) throw Error(mismatch);
  }
  const Shape input = s.model.network->input_shape();
  const PreprocessOptions& p = s.model.preprocessing;
  if (input[1] != p.height || input[2] != p.width) {
    throw Error(fmt::format("preprocessing size {}x{} does not match the model input {}x{} (W x H)",
                            p.width, p.height, input[2], input[1]));
  }
  const Shape layer_shape = s.model.network->OutputShape(o.layer);  // Error naming the layer
  s.grid = DescriptorTokenGrid(*s.model.network, o.layer, s.model.token_layout);
  s.dim = DescriptorLength(layer_shape, s.grid);
  if (!o.filter_path.empty()) s.filter = ReadFeatureMapFilter(o.filter_path);
  if (o.filter) s.filter = o.filter;
  if (s.filter) {
    const std::string where = o.filter_path.empty() ? "DescriberOptions::filter" : o.filter_path;
    CheckFilterMatchesModel(*s.filter, s.model, FilterModelCheck{o.force, o.warning}, where);
    const std::string& f = s.filter->filter_layer;
    ValidateFilter(*s.filter, ZeroableChannels(s.model.network->OutputShape(f), f));
    if (s.filter->filter_layer != o.layer &&
        !s.model.network->ComesBefore(s.filter->filter_layer, o.layer)) {
      throw Error("filter " + where + ": filter layer '" + s.filter->filter_layer +
                  "' comes after the extraction layer '" + o.layer + "'");
    }
    s.describe.zeroings.push_back(
        ToChannelZeroing(*s.filter, *s.model.network, s.model.token_layout));
  }
  s.describe.layer = o.layer;
  s.describe.token_layout = s.model.token_layout;
  s.describe.batch_size = o.batch_size;
  if (o.required_identity) {
    const std::string mismatch = IdentityMismatch(RequiredBy(o), *o.required_identity, identity());
    if (!mismatch.empty()) throw Error(mismatch);
  }
}

Describer::~Describer() = default;
Describer::Describer(Describer&&) noexcept = default;
Describer& Describer::operator=(Describer&&) noexcept = default;

int64_t Describer::dim() const { return impl_->dim; }
const std::string& Describer::layer() const { return impl_->options.layer; }
const DescriberOptions& Describer::options() const { return impl_->options; }
const std::optional<FeatureMapFilter>& Describer::filter() const { return impl_->filter; }
const PreprocessOptions& Describer::preprocessing() const { return impl_->model.preprocessing; }
const std::string& Describer::model_name() const { return impl_->model.name; }
const std::vector<std::string>& Describer::model_files() const { return impl_->model.files; }

const ModelIdentity& Describer::model_identity() const {
  impl_->ComputeIdentity();
  return impl_->model_identity;
}

const DescriptorIdentity& Describer::identity() const {
  impl_->ComputeIdentity();
  return impl_->identity;
}

Tensor Describer::DescribeFiles(const std::vector<std::string>& paths,
                                const ProgressCallback& progress) const {
  const Impl& s = *impl_;
  // Hashing large weights takes a noticeable time: only when the cache needs the key.
  const std::string model_key = s.options.cache.enabled ? identity().model_key : "";
  std::lock_guard<std::mutex> lock(s.network_mutex);
  DescriptorCacheOptions cache = s.options.cache;
  if (!cache.warning) cache.warning = s.options.warning;
  return DescribeImagesCached(*s.model.network, s.model.preprocessing, paths, s.describe, model_key,
                              cache, progress);
}

Tensor Describer::DescribeImages(const std::vector<cv::Mat>& images, PixelFormat format,
                                 const ProgressCallback& progress) const {
  if (images.empty()) throw Error("Describer::DescribeImages: no images given");
  std::vector<cv::Mat> bgr(images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    const cv::Mat& image = images[i];
    if (image.empty()) throw Error("image " + std::to_string(i) + " is empty");
    if (image.depth() != CV_8U) {
      throw Error("image " + std::to_string(i) + ": expected 8-bit pixels (CV_8U), got depth " +
                  std::to_string(image.depth()));
    }
    if (format == PixelFormat::kRGB && image.channels() >= 3) {
      cv::cvtColor(image, bgr[i], image.channels() == 3 ? cv::COLOR_RGB2BGR : cv::COLOR_RGBA2BGRA);
    } else {
      bgr[i] = image;  // a header only: no copy
    }
  }
  Tensor out({static_cast<int64_t>(images.size()), impl_->dim});
  impl_->DescribeDecoded(bgr, out.data(), progress);
  return out;
}

void Describer::DescribePixels(const uint8_t* pixels, int64_t count, int64_t height, int64_t width,
                               PixelFormat format, float* out,
                               const ProgressCallback& progress) const {
  if (count < 1 || height < 1 || width < 1) {
    throw Error(
        fmt::format("pixel buffer: expected N x H x W x 3 with N, H, W >= 1, got {} x {} x {}",
                    count, height, width));
  }
  if (pixels == nullptr || out == nullptr) throw Error("pixel buffer: null pointer");
  const size_t per_image = static_cast<size_t>(height) * width * 3;
  std::vector<cv::Mat> images(count);
  for (int64_t i = 0; i < count; ++i) {
    // A header over the caller's memory: no copy (PreprocessImage only reads it).
    cv::Mat view(static_cast<int>(height), static_cast<int>(width), CV_8UC3,
                 const_cast<uint8_t*>(pixels + i * per_image));
    if (format == PixelFormat::kRGB) {
      cv::cvtColor(view, images[i], cv::COLOR_RGB2BGR);
    } else {
      images[i] = view;
    }
  }
  impl_->DescribeDecoded(images, out, progress);
}

nlohmann::json Describer::ToJson() const {
  const Impl& s = *impl_;
  const PreprocessOptions& p = s.model.preprocessing;
  namespace fs = std::filesystem;
  const auto absolute = [](const std::string& path) {
    return path.empty() ? path : fs::absolute(path).lexically_normal().string();
  };
  nlohmann::json filter = nullptr;
  if (s.filter) {
    filter = {{"filter_layer", s.filter->filter_layer},
              {"removed_channels", s.filter->removed_channels},
              {"file", s.options.filter_path}};
    if (!s.filter->channel_weights.empty()) filter["channel_weights"] = s.filter->channel_weights;
  }
  nlohmann::json doc = {{"model", absolute(s.options.model.model)},
                        {"weights", absolute(s.options.model.weights)},
                        {"layer", s.options.layer},
                        {"filter", filter},
                        {"preprocessing",
                         {{"width", p.width},
                          {"height", p.height},
                          {"crop", {p.crop.top, p.crop.bottom, p.crop.left, p.crop.right}},
                          {"resize", ResizeMethodName(p.resize)},
                          {"channel_order", ToString(p.channel_order)},
                          {"mean", p.mean},
                          {"scale", p.scale},
                          {"std", p.std}}},
                        {"batch_size", s.options.batch_size}};
  // Only when set, so that the files written before the option existed read back unchanged.
  if (p.fast_decode) doc["preprocessing"]["fast_decode"] = true;
  if (s.options.precision != ComputePrecision::kFloat32) {
    doc["precision"] = ToString(s.options.precision);
  }
  return doc;
}

DescriberOptions Describer::OptionsFromJson(const nlohmann::json& doc, const std::string& where) {
  DescriberOptions o;
  try {
    o.model.model = doc.at("model").get<std::string>();
    o.model.weights = doc.at("weights").get<std::string>();
    o.layer = doc.at("layer").get<std::string>();
    o.batch_size = doc.at("batch_size").get<int>();
    const nlohmann::json& p = doc.at("preprocessing");
    o.model.width = p.at("width").get<int>();
    o.model.height = p.at("height").get<int>();
    const std::vector<int> crop = p.at("crop").get<std::vector<int>>();
    if (crop.size() != 4) throw Error(where + ": preprocessing.crop must have 4 values");
    o.model.crop = Crop{crop[0], crop[1], crop[2], crop[3]};
    o.model.resize = ParseResizeMethod(p.at("resize").get<std::string>());
    o.model.channel_order = ChannelOrderFromString(p.at("channel_order").get<std::string>(),
                                                   where + ": preprocessing.channel_order");
    o.model.mean = p.at("mean").get<std::vector<float>>();
    o.model.scale = p.at("scale").get<float>();
    o.model.std = p.at("std").get<std::vector<float>>();
    if (p.contains("fast_decode")) o.model.fast_decode = p.at("fast_decode").get<bool>();
    // A database of bf16 descriptors is described in bf16 again (Localizer::Open).
    if (doc.contains("precision")) {
      o.precision = ComputePrecisionFromString(doc.at("precision").get<std::string>());
    }
    const nlohmann::json& filter = doc.at("filter");
    if (!filter.is_null()) {
      FeatureMapFilter f;
      f.filter_layer = filter.at("filter_layer").get<std::string>();
      f.removed_channels = filter.at("removed_channels").get<std::vector<int64_t>>();
      if (filter.contains("channel_weights")) {
        f.channel_weights = filter.at("channel_weights").get<std::vector<float>>();
      }
      o.filter = std::move(f);
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": malformed describer record (" + e.what() + ")");
  }
  return o;
}

}  // namespace vprfilter
