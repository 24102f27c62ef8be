#include "model_options.h"

#include <filesystem>
#include <sstream>

#include <fmt/format.h>

#include "option_binding.h"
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

void AddModelFlags(CLI::App& command, ModelFlags& flags, bool model_required) {
  auto* model = command.add_option(
      "--model", flags.model,
      "Model card (.json, e.g. models/*.json; docs/model_card.md), ONNX model (.onnx) or Caffe "
      "deploy.prototxt");
  if (model_required) {
    model->required();
  } else {
    model->description(model->get_description() + " (required for --descriptor cnn)");
  }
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
  command.add_flag("--fast-decode", flags.fast_decode,
                   "Decode JPEG files at 1/2, 1/4 or 1/8 size (DCT scaling) when still at least "
                   "the network input: faster, slightly different pixels");
  command.add_option("--threads", flags.threads,
                     "Threads for the forward pass (default: all cores)");
  AddPrecisionFlag(command, flags.precision);
}

void AddPrecisionFlag(CLI::App& command, std::string& value) {
  command
      .add_option("--precision", value,
                  "Arithmetic of the convolutions and matrix products: f32 (the reference), "
                  "bf16 (needs AVX512_BF16; faster, descriptors about 1e-2 off) or "
                  "f32-winograd (3x3 convolutions by Winograd: faster, about 1e-5 off, not "
                  "bit-identical across batch sizes); docs/benchmarks.md")
      ->check(CLI::IsMember({ToString(ComputePrecision::kFloat32),
                             ToString(ComputePrecision::kBFloat16),
                             ToString(ComputePrecision::kFloat32Winograd)}))
      ->capture_default_str();
}

void AddDescriberFlags(CLI::App& command, DescriberFlags& flags, bool layer_required,
                       bool model_required) {
  AddModelFlags(command, flags.model, model_required);
  auto* layer = command.add_option("--layer", flags.options.layer,
                                   "Extraction layer name (see `vprfilter info`)");
  if (layer_required) {
    layer->required();
  } else if (!model_required) {
    layer->description(layer->get_description() + " (required for --descriptor cnn)");
  }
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

void AddPixelFlags(CLI::App& command, PixelFlags& flags) {
  const PixelDescriptorOptions defaults;
  command
      .add_option("--descriptor", flags.descriptor,
                  "cnn: the --layer descriptor of --model (cosine distance); seqslam-pixels: "
                  "SeqSLAM's patch-normalised pixels (SAD; no model; docs/seqslam_pixels.md)")
      ->check(
          CLI::IsMember({ToString(DescriptorKind::kCnn), ToString(DescriptorKind::kSeqSlamPixels)}))
      ->capture_default_str();
  command
      .add_option("--pixel-size", flags.size,
                  "seqslam-pixels: downsampled size WxH (MATLAB imresize, lanczos3)")
      ->default_str(fmt::format("{}x{}", defaults.width, defaults.height));
  flags.patch_size_option = AddBoundOption(command, "--patch-size", flags.options.patch_size,
                                           "PixelDescriptorOptions::patch_size",
                                           "seqslam-pixels: side of the normalised square patches");
  BindFlag(command, "--pixel-size", "PixelDescriptorOptions::width");
  BindFlag(command, "--pixel-size", "PixelDescriptorOptions::height");
}

DescriptorKind PixelFlags::Kind() const { return DescriptorKindFromString(descriptor); }

PixelDescriptorOptions PixelFlags::ToOptions() const {
  PixelDescriptorOptions o = options;
  if (!size.empty()) {
    const ImageSize wh = ParseImageSize(size, "--pixel-size");
    o.width = wh.width;
    o.height = wh.height;
  }
  const bool patch_given = patch_size_option != nullptr && patch_size_option->count() > 0;
  if (Kind() == DescriptorKind::kCnn && (!size.empty() || patch_given)) {
    throw Error("--pixel-size and --patch-size need --descriptor seqslam-pixels");
  }
  o.Check();
  return o;
}

DescriberOptions DescriberFlags::ToOptions() const {
  DescriberOptions o = options;
  o.model = model.ToSource();
  o.num_threads = model.threads;
  o.precision = ComputePrecisionFromString(model.precision);
  o.cache.dir = cache_dir;
  o.cache.enabled = !no_cache;
  o.cache.warning = PrintWarning;
  o.warning = PrintWarning;
  return o;
}

ModelSource ModelFlags::ToSource() const {
  ModelSource source;
  source.model = model;
  source.weights = weights;
  if (!size.empty()) {
    const ImageSize wh = ParseImageSize(size, "--size");
    source.width = wh.width;
    source.height = wh.height;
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
  if (fast_decode) source.fast_decode = true;
  return source;
}

}  // namespace vprfilter::cli
