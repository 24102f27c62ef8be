// vprfilter match: describe a reference and a query folder, match every query (method.md §6) and,
// with a ground truth, evaluate (method.md §7). A thin layer over the library's RunMatchPipeline;
// outputs in --out DIR, see docs/cli.md.

#include <map>
#include <memory>

#include <fmt/format.h>

#include "commands.h"
#include "ground_truth_options.h"
#include "index_options.h"
#include "model_options.h"
#include "option_binding.h"
#include "parallel_cli.h"
#include "progress_output.h"
#include "sequence_options.h"
#include "vprfilter/core/error.h"
#include "vprfilter/evaluation/evaluation_outputs.h"
#include "vprfilter/facade/match_pipeline.h"

namespace vprfilter::cli {
namespace {

struct MatchFlags {
  DescriberFlags describer;
  PixelFlags pixels;
  GroundTruthFlags truth;
  MatchPipelineOptions options;  // folders, out, k, top_only, report bound directly
  bool sequence = false;
  SequenceFlags sequence_flags;
  bool quiet = false;
};

void RunMatch(const MatchFlags& f, const CLI::App& command) {
  RequireSequenceFlag(command, f.sequence, "--sequence");
  MatchPipelineOptions o = f.options;
  o.descriptor = f.pixels.Kind();
  o.pixels = f.pixels.ToOptions();
  o.describer = f.describer.ToOptions();
  o.ground_truth = f.truth.ToSource();
  o.window = f.truth.Window();
  o.queries = f.truth.queries;
  o.warning = PrintWarning;
  if (f.sequence) o.sequence = f.sequence_flags.ToOptions();
  std::map<std::string, std::unique_ptr<ProgressReporter>> reporters;
  o.progress = [&](const std::string& stage, size_t done, size_t total) {
    auto& reporter = reporters[stage];
    if (!reporter) reporter = std::make_unique<ProgressReporter>(stage, total, f.quiet);
    reporter->Update(done);
  };
  o.communicator = communicator();
  const MatchPipelineResult result = RunMatchPipeline(o);
  if (!IsRootRank()) return;
  if (result.evaluation) fmt::print("{}", FormatMetrics(*result.evaluation));
  if (result.sequence) {
    const SequenceEvaluation& s = *result.sequence;
    fmt::print("sequence matching ({} placement, ds {}): {} of {} queries matched{}\n",
               ToString(o.sequence->placement), o.sequence->EffectiveDs(), s.evaluated.size(),
               s.matches.size(), s.unmatched.empty() ? "" : " (the others are not evaluated)");
    if (s.report) fmt::print("{}", FormatMetrics(*s.report));
  }
  if (!f.quiet) {
    fmt::print(stderr, "matched {} queries against {} references into {}\n",
               result.query_images.size(), result.reference_images.size(), o.out_dir);
  }
}

}  // namespace

void RegisterMatch(CLI::App& app) {
  auto* command = app.add_subcommand(
      "match",
      "Describe a reference and a query folder, match each query (docs/method.md §6) and "
      "evaluate with a ground truth (docs/method.md §7)");
  auto f = std::make_shared<MatchFlags>();
  // Neither --model nor --layer for --descriptor seqslam-pixels; the library names what is missing.
  AddDescriberFlags(*command, f->describer, false, false);
  AddPixelFlags(*command, f->pixels);
  BindFlag(*command, "--descriptor", "MatchPipelineOptions::descriptor");
  command
      ->add_option("--reference", f->options.reference_dir,
                   "Reference image folder (natural sort order)")
      ->required();
  command->add_option("--query", f->options.query_dir, "Query image folder (natural sort order)")
      ->required();
  command
      ->add_option("--out", f->options.out_dir,
                   "Output folder: distances.npy, matches.csv, summary.json (+ pr_paper.csv, "
                   "pr_standard.csv with a ground truth)")
      ->required();
  AddGroundTruthFlags(*command, f->truth);
  command->add_option("--top", f->options.k, "Nearest references listed per query")
      ->capture_default_str();
  command->add_flag("--report", f->options.report,
                    "Also write OUT/report/: PR curves, distance matrix and match examples as "
                    "PNG, and a self-contained report.html (needs a ground truth)");
  command->add_flag("--top-only", f->options.top_only,
                    "Keep only the top matches (blocked, constant memory); no distances.npy");
  BindFlag(*command, "--top-only", "MatchPipelineOptions::top_only");
  // Approximate top-only matching: the index is built over the references of this run.
  AddIndexFlags(*command, f->options.index);
  BindFlag(*command, "--index", "MatchPipelineOptions::index");
  AddIndexSearchFlags(*command, f->options.index_search);
  command->add_flag("--sequence", f->sequence,
                    "Also sequence matching (docs/sequence.md) on the distance matrix, evaluated "
                    "into OUT/sequence/ (needs consecutive query frames: no --queries step)");
  BindFlag(*command, "--sequence", "MatchPipelineOptions::sequence");
  AddSequenceFlags(*command, f->sequence_flags);
  command->add_flag("--quiet", f->quiet, "No progress output");
  command->callback([f, command]() { RunMatch(*f, *command); });
}

}  // namespace vprfilter::cli
