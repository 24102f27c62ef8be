#pragma once

// The model and preprocessing flags shared by every command that runs a network.

#include <string>

#include <CLI/CLI.hpp>

#include "vprfilter/core/callbacks.h"
#include "vprfilter/descriptors/pixel_descriptor.h"
#include "vprfilter/facade/describer.h"
#include "vprfilter/model/model.h"

namespace vprfilter::cli {

struct ModelFlags {
  std::string model, weights, size, mean, std, resize, crop;
  float scale = 1;
  CLI::Option* scale_option = nullptr;  // to tell a given --scale from the default
  bool bgr = false, rgb = false, fast_decode = false;
  int threads = 0;
  std::string precision = ToString(NetworkOptions{}.precision);  // NetworkOptions::precision

  // Turns the flags into a ModelSource; Error naming the flag for malformed values.
  ModelSource ToSource() const;
};

// `model_required`: false where --model is not needed for every run (--descriptor
// seqslam-pixels); the library then reports a missing model.
void AddModelFlags(CLI::App& command, ModelFlags& flags, bool model_required = true);
// --precision f32|bf16 (NetworkOptions::precision) writing into `value`.
void AddPrecisionFlag(CLI::App& command, std::string& value);

// The flags of every command that describes images: model, --layer, --filter, --force, --batch,
// the cache, --threads; bound to a DescriberOptions whose defaults they show.
struct DescriberFlags {
  ModelFlags model;
  DescriberOptions options;  // layer, filter_path, force, batch_size, cache bound directly
  std::string cache_dir;
  bool no_cache = false;

  // The options with the model flags and the cache folded in; Error naming the flag.
  DescriberOptions ToOptions() const;
};

// `layer_required`: false where the layer can come from elsewhere (a database) or is not needed
// (seqslam-pixels); `model_required` as for AddModelFlags.
void AddDescriberFlags(CLI::App& command, DescriberFlags& flags, bool layer_required = true,
                       bool model_required = true);

// --descriptor cnn|seqslam-pixels, --pixel-size WxH, --patch-size N (describe, match): SeqSLAM's
// raw-pixel descriptors instead of a CNN layer.
struct PixelFlags {
  std::string descriptor = ToString(DescriptorKind::kCnn);
  std::string size;                          // WxH; empty: PixelDescriptorOptions' default
  PixelDescriptorOptions options;            // patch_size bound directly
  CLI::Option* patch_size_option = nullptr;  // to tell a given --patch-size from the default

  DescriptorKind Kind() const;
  // The options with --pixel-size folded in; Error naming the flag.
  PixelDescriptorOptions ToOptions() const;
};
void AddPixelFlags(CLI::App& command, PixelFlags& flags);

}  // namespace vprfilter::cli
