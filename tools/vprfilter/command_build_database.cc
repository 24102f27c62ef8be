// vprfilter build-database: describe a folder of reference images into a place database file
// (docs/formats.md, "Place database") that `localize` and the library's PlaceDatabase read.

#include <filesystem>

#include <fmt/format.h>

#include "commands.h"
#include "index_options.h"
#include "model_options.h"
#include "option_binding.h"
#include "parallel_cli.h"
#include "progress_output.h"
#include "vprfilter/core/error.h"
#include "vprfilter/facade/describer.h"
#include "vprfilter/facade/place_database.h"
#include "vprfilter/facade/store_database.h"
#include "vprfilter/parallel/distribute.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter::cli {
namespace {

struct BuildDatabaseFlags {
  DescriberFlags describer;
  std::string images, out;
  std::string descriptors;  // a descriptor store manifest instead of --images
  PlaceIndexOptions index;  // factory, train_size, pca_dim bound directly
  bool quiet = false;
};

// With --index, builds the index; writes the file, then says what was written (`what`: the
// references and their descriptors).
void IndexAndSave(PlaceDatabase& database, const BuildDatabaseFlags& f, const std::string& what) {
  if (!f.index.factory.empty()) database.BuildIndex(f.index);
  database.Save(f.out);
  if (f.quiet) return;
  fmt::print(stderr, "wrote a database of {} to {}\n", what, f.out);
  if (const PlaceIndex* index = database.index()) {
    fmt::print(stderr, "with the index {} (trained on {} references{}), {} bytes\n",
               f.index.factory, index->info().at("train_size").get<int64_t>(),
               f.index.pca_dim > 0 ? fmt::format(", PCA to {}", f.index.pca_dim) : "",
               index->MemoryBytes());
  }
}

void RunBuildDatabase(const BuildDatabaseFlags& f) {
  namespace fs = std::filesystem;
  if (fs::is_directory(f.out)) throw Error("--out " + f.out + ": is a folder, expected a file");
  if (f.images.empty() == f.descriptors.empty()) {
    throw Error("give either --images (with --model and --layer) or --descriptors MANIFEST.json");
  }
  if (!f.descriptors.empty()) {
    // Shard by shard from the mapped files: the descriptors are held once and not described again.
    // Nothing to spread over ranks: rank 0 alone reads and writes.
    if (!IsRootRank()) return;
    PlaceDatabase database = PlaceDatabaseFromStore(DescriptorStore::Open(f.descriptors));
    IndexAndSave(
        database, f,
        fmt::format("{} references (descriptors of length {})", database.size(), database.dim()));
    return;
  }
  const std::vector<std::string> images = ListImages(f.images);
  const Describer describer(f.describer.ToOptions());
  // Images over the ranks in whole batches (one process: all here), gathered in order on rank 0.
  const size_t batch = static_cast<size_t>(describer.options().batch_size);
  ProgressReporter progress("describe " + describer.layer(), RootShare(images.size(), batch),
                            f.quiet);
  const Tensor descriptors =
      RowsOnRanks(communicator(), images.size(), batch, [&](const ItemBlock& b) {
        return describer.DescribeFiles({images.begin() + b.begin, images.begin() + b.end},
                                       [&](size_t done) { progress.Update(done); });
      });
  if (!IsRootRank()) return;
  // References are named by their file name: what a user recognises in localize's output.
  std::vector<std::string> names;
  for (const std::string& path : images) names.push_back(fs::path(path).filename().string());
  PlaceDatabase database(describer);  // records the describer: `localize` needs only the file
  database.Add(descriptors, names);
  database.metadata()["images"] = fs::absolute(f.images).lexically_normal().string();
  IndexAndSave(database, f,
               fmt::format("{} references ({} at {}, descriptors of length {})", database.size(),
                           describer.model_name(), describer.layer(), describer.dim()));
}

}  // namespace

void RegisterBuildDatabase(CLI::App& app) {
  auto* command = app.add_subcommand(
      "build-database",
      "Describe a folder of reference images into a place database for `localize`");
  auto f = std::make_shared<BuildDatabaseFlags>();
  AddDescriberFlags(*command, f->describer);
  // Not needed with --descriptors; the library names a missing one for --images.
  command->get_option("--model")->required(false);
  command->get_option("--layer")->required(false);
  auto* images = command->add_option(
      "--images", f->images, "Reference image folder (.jpg/.jpeg/.png/.bmp, natural sort order)");
  command
      ->add_option("--descriptors", f->descriptors,
                   "Instead of --images: a descriptor store manifest .json (`describe --shard`, "
                   "docs/formats.md), read from its memory-mapped shards")
      ->excludes(images)
      ->excludes("--model")
      ->excludes("--layer")
      ->excludes("--filter");
  command->add_option("--out", f->out, "Output database file (docs/formats.md)")->required();
  AddIndexFlags(*command, f->index);
  command->add_flag("--quiet", f->quiet, "No progress output");
  command->callback([f]() { RunBuildDatabase(*f); });
}

}  // namespace vprfilter::cli
