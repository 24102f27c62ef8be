#include <fmt/format.h>

#include "commands.h"
#include "model_options.h"
#include "option_binding.h"
#include "progress_output.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/descriptors/descriptor_cache.h"
#include "vprfilter/descriptors/image_describer.h"
#include "vprfilter/model/model_identity.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter::cli {
namespace {

struct DescribeFlags {
  ModelFlags model;
  std::string layer, images, out, filter;
  int batch = 16;
  bool quiet = false;
  bool force = false;     // accept a filter calibrated for other weights
  std::string cache_dir;  // empty: DefaultDescriptorCacheDir()
  bool no_cache = false;
};

void RunDescribe(const DescribeFlags& f) {
  if (f.out.size() < 4 || f.out.substr(f.out.size() - 4) != ".npy") {
    throw Error("--out " + f.out + ": expected a .npy file name");
  }
  const std::vector<std::string> images = ListImages(f.images);
  Model model = LoadModel(f.model.ToSource(), NetworkOptions{f.model.threads});
  DescribeOptions options;
  options.layer = f.layer;
  options.batch_size = f.batch;
  model.network->OutputShape(f.layer);  // unknown layer: fail before reading any image
  if (!f.filter.empty()) {
    options.zeroings.push_back(LoadFilterFlag(f.filter, f.force, model, f.layer));
  }
  DescriptorCacheOptions cache{f.cache_dir, !f.no_cache, PrintWarning};
  // Hashing the weights only when the cache is used.
  const std::string model_key = cache.enabled ? ModelIdentityKey(IdentifyModel(model)) : "";
  ProgressReporter progress("describe " + f.layer, images.size(), f.quiet);
  const Tensor descriptors =
      DescribeImagesCached(model.network.get()[0], model.preprocessing, images, options, model_key,
                           cache, [&](size_t done) { progress.Update(done); });
  WriteNpy(f.out, descriptors);
  if (!f.quiet) {
    fmt::print(stderr, "wrote {} descriptors of length {} to {}\n", descriptors.dim(0),
               descriptors.dim(1), f.out);
  }
}

}  // namespace

void RegisterDescribe(CLI::App& app) {
  auto* command = app.add_subcommand(
      "describe", "Describe the images of a folder at one layer (method.md section 2) into a .npy");
  auto f = std::make_shared<DescribeFlags>();
  AddModelFlags(*command, f->model);
  command->add_option("--layer", f->layer, "Extraction layer name (see `vprfilter info`)")
      ->required();
  command
      ->add_option("--images", f->images,
                   "Folder of .jpg/.jpeg/.png/.bmp images, taken in natural sort order")
      ->required();
  command->add_option("--out", f->out, "Output .npy: float32, N x D, C order")->required();
  command->add_option("--batch", f->batch, "Images per forward pass (default 16)");
  command->add_option("--filter", f->filter, "Feature-map filter JSON applied while describing");
  command->add_flag("--quiet", f->quiet, "No progress output");
  command->add_flag("--force", f->force,
                    "Use --filter even if it was calibrated for other model weights");
  command->add_option(
      "--cache-dir", f->cache_dir,
      "Descriptor cache folder (default ${XDG_CACHE_HOME:-$HOME/.cache}/vprfilter)");
  command->add_flag("--no-cache", f->no_cache, "Neither read nor write the descriptor cache");
  command->callback([f]() { RunDescribe(*f); });
}

}  // namespace vprfilter::cli
