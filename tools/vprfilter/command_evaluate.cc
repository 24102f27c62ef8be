// vprfilter evaluate: the library's EvaluateFiles (include/vprfilter/facade/evaluate_distances.h)
// on a distance matrix or two descriptor files; prints the headline metrics.

#include <fmt/format.h>

#include "commands.h"
#include "ground_truth_options.h"
#include "option_binding.h"
#include "vprfilter/evaluation/evaluation_outputs.h"
#include "vprfilter/facade/evaluate_distances.h"
#include "vprfilter/matching/top_matches.h"

namespace vprfilter::cli {
namespace {

struct EvaluateFlags {
  EvaluateFilesOptions options;  // the files and --out bound directly
  std::string distance;          // empty: the library's default
  GroundTruthFlags truth;
};

void RunEvaluate(const EvaluateFlags& f) {
  EvaluateFilesOptions o = f.options;
  if (!f.distance.empty()) o.distance = DistanceKindFromString(f.distance);
  o.ground_truth = f.truth.ToSource();
  o.evaluation.window = f.truth.Window();
  o.evaluation.queries = f.truth.queries;
  o.evaluation.warning = PrintWarning;
  fmt::print("{}", FormatMetrics(EvaluateFiles(o).report));
}

}  // namespace

void RegisterEvaluate(CLI::App& app) {
  auto* command = app.add_subcommand("evaluate",
                                     "Paper PR (quality), Recall@1/5/10/20 and standard PR "
                                     "(docs/method.md §7) from a distance matrix or "
                                     "two descriptor files");
  auto f = std::make_shared<EvaluateFlags>();
  AddBoundOption(*command, "--distances", f->options.distances, "EvaluateFilesOptions::distances",
                 "Distance matrix .npy, queries x references (as `match` writes it)");
  AddBoundOption(*command, "--query-desc", f->options.query_descriptors,
                 "EvaluateFilesOptions::query_descriptors",
                 "Query descriptors .npy (Q x D) or descriptor store manifest .json");
  AddBoundOption(*command, "--reference-desc", f->options.reference_descriptors,
                 "EvaluateFilesOptions::reference_descriptors",
                 "Reference descriptors .npy (R x D) or descriptor store manifest .json "
                 "(matched from its memory-mapped shards)");
  command
      ->add_option("--distance", f->distance,
                   "Distance of the descriptor files: cosine (CNN descriptors) or sad "
                   "(seqslam-pixels; docs/seqslam_pixels.md)")
      ->check(CLI::IsMember({ToString(DistanceKind::kCosine), ToString(DistanceKind::kSad)}))
      ->default_str(ToString(TopMatchOptions{}.distance));
  BindFlag(*command, "--distance", "EvaluateFilesOptions::distance");
  AddGroundTruthFlags(*command, f->truth);
  BindFlag(*command, "--gt-tolerance, --gt-matrix, --gt-npy, --gt-csv or --gt-gps",
           "EvaluateFilesOptions::ground_truth");
  AddBoundOption(*command, "--out", f->options.evaluation.out_dir, "EvaluationOptions::out_dir",
                 "Output folder: summary.json, pr_paper.csv, pr_standard.csv (default: print "
                 "only)");
  command->callback([f]() { RunEvaluate(*f); });
}

}  // namespace vprfilter::cli
