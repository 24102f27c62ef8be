// vprfilter describe: a folder of images -> one .npy of descriptors (method.md §2), through the
// library's Describer, or SeqSLAM's raw-pixel descriptors (--descriptor seqslam-pixels).

#include <filesystem>

#include <fmt/format.h>

#include "commands.h"
#include "model_options.h"
#include "option_binding.h"
#include "parallel_cli.h"
#include "progress_output.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/descriptors/descriptor_store.h"
#include "vprfilter/descriptors/pixel_descriptor.h"
#include "vprfilter/facade/describer.h"
#include "vprfilter/parallel/distribute.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter::cli {
namespace {

struct DescribeFlags {
  DescriberFlags describer;
  PixelFlags pixels;
  std::string images, out;
  std::string shard;  // "I/N": a descriptor store shard (--out is then the manifest .json)
  bool quiet = false;
};

// After a shard run: the manifest once all shards are there, else how many are.
void CompleteStore(const std::string& manifest, const ShardSpec& shard, bool quiet) {
  const std::vector<int64_t> missing = CompleteDescriptorManifest(manifest, shard.count);
  if (quiet) return;
  if (missing.empty()) {
    fmt::print(stderr, "all {} shards present: wrote the manifest {}\n", shard.count, manifest);
  } else {
    fmt::print(stderr, "{} of {} shards present; the last one to finish writes {}\n",
               shard.count - static_cast<int64_t>(missing.size()), shard.count, manifest);
  }
}

void RunDescribe(const DescribeFlags& f) {
  const bool store = IsDescriptorManifest(f.out);
  if (!store && (f.out.size() < 4 || f.out.substr(f.out.size() - 4) != ".npy")) {
    throw Error("--out " + f.out + ": expected a .npy file name, or a .json descriptor store");
  }
  if (!f.shard.empty() && !store) {
    throw Error("--shard writes a descriptor store: --out must name its manifest .json, got " +
                f.out);
  }
  const ShardSpec shard = f.shard.empty() ? ShardSpec{} : ParseShardSpec(f.shard);
  std::vector<std::string> images = ListImages(f.images);
  DescriptorStoreInfo info;
  for (const std::string& path : images) {
    info.names.push_back(std::filesystem::path(path).filename().string());
  }
  info.batch_size = f.describer.options.batch_size;
  info.provenance["images"] = std::filesystem::absolute(f.images).lexically_normal().string();
  if (store) {
    // A contiguous block of whole batches, so its forward passes are those of a full run.
    const RowRange rows = ShardRows(static_cast<int64_t>(images.size()),
                                    std::max<int64_t>(info.batch_size, 1), shard);
    images = std::vector<std::string>(images.begin() + rows.first,
                                      images.begin() + rows.first + rows.count);
  }
  Tensor descriptors;
  if (f.pixels.Kind() == DescriptorKind::kSeqSlamPixels) {
    const PixelDescriptorOptions pixels = f.pixels.ToOptions();
    const DescriberOptions& unused = f.describer.options;
    if (!f.describer.model.model.empty() || !unused.layer.empty() || !unused.filter_path.empty()) {
      throw Error("--descriptor seqslam-pixels uses no --model, --layer or --filter");
    }
    info.dim = PixelDescriptorLength(pixels);
    ProgressReporter progress("describe " + pixels.Describe(), RootShare(images.size(), 1),
                              f.quiet);
    // Images over the ranks (one process: all here), gathered in order on rank 0. An empty shard
    // (fewer batches than shards) still writes its files.
    descriptors =
        images.empty()
            ? Tensor({0, info.dim})
            : RowsOnRanks(communicator(), images.size(), 1, [&](const ItemBlock& b) {
                return DescribePixelFiles(
                    {images.begin() + b.begin, images.begin() + b.end}, pixels,
                    [&](size_t done) { progress.Update(done); }, f.describer.model.threads);
              });
    info.source = {
        {"descriptor", ToString(DescriptorKind::kSeqSlamPixels)},
        {"pixels",
         {{"width", pixels.width}, {"height", pixels.height}, {"patch_size", pixels.patch_size}}}};
  } else {
    f.pixels.ToOptions();  // --pixel-size / --patch-size without seqslam-pixels: an error
    const Describer describer(f.describer.ToOptions());
    info.dim = describer.dim();
    // Whole batches per rank (a shard starts at a batch boundary): each descriptor is the
    // one-process one, bit for bit.
    const size_t batch = static_cast<size_t>(describer.options().batch_size);
    ProgressReporter progress("describe " + describer.layer(), RootShare(images.size(), batch),
                              f.quiet);
    descriptors =
        images.empty()
            ? Tensor({0, info.dim})
            : RowsOnRanks(communicator(), images.size(), batch, [&](const ItemBlock& b) {
                return describer.DescribeFiles({images.begin() + b.begin, images.begin() + b.end},
                                               [&](size_t done) { progress.Update(done); });
              });
    if (store) {  // hashes the model files: only when recorded
      info.source = {{"descriptor", ToString(DescriptorKind::kCnn)},
                     {"identity", DescriptorIdentityToJson(describer.identity())}};
      info.provenance["describer"] = describer.ToJson();
    }
  }
  if (!IsRootRank()) return;
  if (store) {
    WriteDescriptorShard(f.out, shard, info, descriptors);
    if (!f.quiet) {
      fmt::print(stderr,
                 "wrote shard {} of {} of the descriptor store {} ({} descriptors of length {}) "
                 "to {} and {}\n",
                 shard.index, shard.count, f.out, descriptors.dim(0), info.dim,
                 ShardNpyPath(f.out, shard), ShardManifestPath(f.out, shard));
    }
    CompleteStore(f.out, shard, f.quiet);
    return;
  }
  WriteNpy(f.out, descriptors);
  if (!f.quiet) {
    fmt::print(stderr, "wrote {} descriptors of length {} to {}\n", descriptors.dim(0),
               descriptors.dim(1), f.out);
  }
}

}  // namespace

void RegisterDescribe(CLI::App& app) {
  auto* command = app.add_subcommand(
      "describe", "Describe the images of a folder at one layer (docs/method.md §2) into a .npy");
  auto f = std::make_shared<DescribeFlags>();
  // Neither --model nor --layer for --descriptor seqslam-pixels; the library names what is missing.
  AddDescriberFlags(*command, f->describer, false, false);
  AddPixelFlags(*command, f->pixels);
  command
      ->add_option("--images", f->images,
                   "Folder of .jpg/.jpeg/.png/.bmp images, taken in natural sort order")
      ->required();
  command
      ->add_option("--out", f->out,
                   "Output .npy (float32, N x D, C order), or a descriptor store manifest .json "
                   "(docs/formats.md): shard files beside it, see --shard")
      ->required();
  command->add_option("--shard", f->shard,
                      "I/N: describe only shard I (0-based) of N, a contiguous block of whole "
                      "batches, into OUT.shard-I-of-N.npy/.json; the run completing the set "
                      "writes the manifest --out (default with a .json --out: 0/1)");
  command->add_flag("--quiet", f->quiet, "No progress output");
  command->callback([f]() { RunDescribe(*f); });
}

}  // namespace vprfilter::cli
