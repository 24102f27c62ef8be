#include <fmt/format.h>

#include "commands.h"
#include "option_binding.h"
#include "vprfilter/calibration/mat_filter_import.h"
#include "vprfilter/core/error.h"
#include "vprfilter/filtering/feature_map_filter.h"

namespace vprfilter::cli {
namespace {

struct ImportFilterFlags {
  std::string mat, out;
  MatFilterImportOptions options;
};

void RunImportFilter(const ImportFilterFlags& f) {
  const FeatureMapFilter filter = ImportMatFilter(f.mat, f.options);
  WriteFeatureMapFilter(f.out, filter);
  fmt::print(stderr, "wrote {}: layer '{}', {} of {} maps removed (vote > {:g} x {})\n", f.out,
             filter.filter_layer, filter.removed_channels.size(),
             filter.extra["channels"].get<int64_t>(), f.options.vote_threshold,
             filter.extra["num_sets"].get<int64_t>());
}

}  // namespace

void RegisterImportFilter(CLI::App& app) {
  auto* command = app.add_subcommand(
      "import-filter",
      "Convert the authors' MATLAB calibrated filter (.mat, Filter-Early-Match-Late) to a filter "
      "JSON");
  auto f = std::make_shared<ImportFilterFlags>();
  command->add_option("--mat", f->mat, "The authors' *_finalMaps_*.mat file")->required();
  command->add_option("--out", f->out, "Output filter JSON")->required();
  AddBoundOption(*command, "--vote", f->options.vote_threshold,
                 "MatFilterImportOptions::vote_threshold",
                 "Remove maps with votes > VOTE x sets (the default is the authors' deployment)")
      ->check(CLI::Range(0.0, 1.0));
  AddBoundOption(*command, "--filter-layer", f->options.filter_layer,
                 "MatFilterImportOptions::filter_layer",
                 "Our name of the file's filter layer (the default: HybridNet's layer 7)");
  AddBoundOption(*command, "--extract-layer", f->options.extract_layer,
                 "MatFilterImportOptions::extract_layer",
                 "Our name of the file's extraction layer (the default: HybridNet's layer 15)");
  command->callback([f]() { RunImportFilter(*f); });
}

}  // namespace vprfilter::cli
