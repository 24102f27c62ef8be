#include "model_options.h"

#include <cstdio>
#include <filesystem>
#include <sstream>

#include "vprfilter/core/error.h"
#include "vprfilter/filtering/feature_map_filter.h"
#include "vprfilter/model/model_identity.h"

namespace vprfilter::cli {
namespace {

std::vector<float> ParseFloats(const std::string& text, const std::string& flag, size_t count) {
  std::vector<float> values;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      size_t used = 0;
      values.push_back(std::stof(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw Error(flag + " " + text + ": '" + item + "' is not a number");
    }
  }
  if (values.size() != count) {
    throw Error(flag + " " + text + ": expected " + std::to_string(count) +
                " comma-separated numbers");
  }
  return values;
}

}  // namespace

void AddModelFlags(CLI::App& command, ModelFlags& flags) {
  command
      .add_option("--model", flags.model,
                  "Model card (.json, see models/), ONNX model (.onnx) or Caffe "
                  "deploy.prototxt")
      ->required();
  command.add_option("--weights", flags.weights,
                     "Caffe .caffemodel (for a .prototxt, or to override a card's weights)");
  command.add_option("--size", flags.size, "Network input size WxH (default: from the model)");
  command.add_option("--mean", flags.mean,
                     "Per-channel mean B,G,R (network input order) or a mean image "
                     "(.npy/.binaryproto) (default 0)");
  command.add_flag("--bgr", flags.bgr, "Network input is BGR (default for Caffe)");
  command.add_flag("--rgb", flags.rgb, "Network input is RGB (default for ONNX)");
  flags.scale_option =
      command.add_option("--scale", flags.scale, "Multiply (pixel - mean) by S (default 1)");
  command.add_option("--std", flags.std, "Per-channel std A,B,C: divide by it (default 1)");
  command.add_option("--resize", flags.resize,
                     "lanczos (default, as in the paper) | linear | area");
  command.add_option("--crop", flags.crop, "Pixels cropped from the original: T,B,L,R");
  command.add_option("--threads", flags.threads,
                     "Threads for the forward pass (default: all cores)");
}

void AddDescriberFlags(CLI::App& command, DescriberFlags& flags, bool layer_required) {
  AddModelFlags(command, flags.model);
  auto* layer = command.add_option("--layer", flags.options.layer,
                                   "Extraction layer name (see `vprfilter info`)");
  if (layer_required) layer->required();
  command.add_option("--filter", flags.options.filter_path,
                     "Feature-map filter JSON applied while describing");
  command.add_flag("--force", flags.options.force,
                   "Use --filter even if it was calibrated for other model weights");
  command.add_option("--batch", flags.options.batch_size, "Images per forward pass")
      ->capture_default_str();
  command.add_option("--cache-dir", flags.cache_dir,
                     "Descriptor cache folder (default ${XDG_CACHE_HOME:-$HOME/.cache}/vprfilter)");
  command.add_flag("--no-cache", flags.no_cache, "Neither read nor write the descriptor cache");
}

DescriberOptions DescriberFlags::ToOptions() const {
  DescriberOptions o = options;
  o.model = model.ToSource();
  o.num_threads = model.threads;
  o.cache.dir = cache_dir;
  o.cache.enabled = !no_cache;
  o.warning = StderrWarning();
  if (o.batch_size < 1) {
    throw Error("--batch must be >= 1, got " + std::to_string(o.batch_size));
  }
  return o;
}

WarningCallback StderrWarning() {
  return [](const std::string& message) { std::fprintf(stderr, "warning: %s\n", message.c_str()); };
}

ModelSource ModelFlags::ToSource() const {
  ModelSource source;
  source.model = model;
  source.weights = weights;
  if (!size.empty()) {
    const size_t x = size.find('x');
    try {
      if (x == std::string::npos) throw std::invalid_argument(size);
      source.width = std::stoi(size.substr(0, x));
      source.height = std::stoi(size.substr(x + 1));
    } catch (const std::exception&) {
      throw Error("--size " + size + ": expected WxH, e.g. 227x227");
    }
    if (*source.width < 1 || *source.height < 1) throw Error("--size must be positive");
  }
  if (bgr && rgb) throw Error("--bgr and --rgb exclude each other");
  if (bgr) source.channel_order = ChannelOrder::kBGR;
  if (rgb) source.channel_order = ChannelOrder::kRGB;
  if (!mean.empty()) {
    const std::string ext = std::filesystem::path(mean).extension().string();
    source.mean = (ext == ".npy" || ext == ".binaryproto") ? ReadChannelMeans(mean)
                                                           : ParseFloats(mean, "--mean", 3);
  }
  if (scale_option != nullptr && scale_option->count() > 0) source.scale = scale;
  if (!std.empty()) source.std = ParseFloats(std, "--std", 3);
  if (!resize.empty()) source.resize = ParseResizeMethod(resize);
  if (!crop.empty()) source.crop = ParseCrop(crop);
  return source;
}

}  // namespace vprfilter::cli
