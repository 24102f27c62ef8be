// vprfilter sequence: SeqSLAM sequence matching (docs/sequence.md) on a distance matrix, evaluated
// like `evaluate` (same summary.json metrics, plus matches.csv).

#include <fmt/format.h>

#include "commands.h"
#include "ground_truth_options.h"
#include "option_binding.h"
#include "sequence_options.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/index_range.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/evaluation/evaluation_outputs.h"
#include "vprfilter/facade/sequence_evaluation.h"

namespace vprfilter::cli {
namespace {

struct SequenceCommandFlags {
  std::string distances, out;
  int64_t k = kDefaultK;
  int threads = 0;
  GroundTruthFlags truth;
  SequenceFlags sequence;
};

// "0..4, 195..199": runs of consecutive indices.
std::string Ranges(const std::vector<int64_t>& indices) {
  std::string text;
  for (size_t i = 0; i < indices.size();) {
    size_t j = i;
    while (j + 1 < indices.size() && indices[j + 1] == indices[j] + 1) ++j;
    text += (text.empty() ? "" : ", ") +
            (i == j ? std::to_string(indices[i]) : fmt::format("{}..{}", indices[i], indices[j]));
    i = j + 1;
  }
  return text;
}

void RunSequence(const SequenceCommandFlags& f) {
  if (f.truth.window_option->count() > 0) {
    throw Error(
        "--window is the single-frame quality window; sequence matching uses "
        "--uniqueness-window");
  }
  const GroundTruthSource source = f.truth.ToSource();
  SequenceOptions options = f.sequence.ToOptions();
  options.num_threads = f.threads;
  const Tensor all = ReadNpy(f.distances);
  if (all.rank() != 2) {
    throw Error("--distances " + f.distances + ": expected a queries x references matrix, got " +
                ShapeToString(all.shape()));
  }
  // The whole stream is searched (a sequence needs its neighbours); --queries only picks which
  // queries are evaluated.
  const int64_t num_queries = all.dim(0);
  std::vector<int64_t> rows(num_queries);
  for (int64_t i = 0; i < num_queries; ++i) rows[i] = i;
  const std::vector<int64_t> asked = SelectQueryIndices(f.truth.queries, num_queries, "--queries");
  nlohmann::json protocol =
      EvaluationProtocol(source.ToJson(), DefaultQualityWindow(source), f.truth.queries, asked);
  protocol["sources"] = {{"distances", f.distances}};
  protocol["distance"] = "given";  // as `evaluate --distances`: whatever produced the matrix
  protocol["filter"] = nullptr;
  const SequenceEvaluation e = EvaluateSequences(all, options, asked, rows, num_queries, source,
                                                 protocol, f.k, PrintWarning);
  fmt::print("sequence matching ({} placement, ds {}): {} of {} queries matched\n",
             ToString(options.placement), options.EffectiveDs(), e.evaluated.size(), asked.size());
  if (!e.unmatched.empty()) {
    fmt::print("not evaluated (no sequence match): {}\n", Ranges(e.unmatched));
  }
  if (e.report) fmt::print("{}", FormatMetrics(*e.report));
  if (!f.out.empty()) WriteSequenceEvaluation(f.out, e, f.k);
}

}  // namespace

void RegisterSequence(CLI::App& app) {
  auto* command = app.add_subcommand(
      "sequence",
      "SeqSLAM sequence matching (OpenSeqSLAM semantics, docs/sequence.md) on a distance matrix, "
      "evaluated like `evaluate`");
  auto f = std::make_shared<SequenceCommandFlags>();
  command
      ->add_option("--distances", f->distances,
                   "Distance matrix .npy, queries x references, the queries in traverse order (as "
                   "`match` writes it without --queries)")
      ->required();
  command->add_option("--out", f->out,
                      "Output folder: matches.csv, summary.json, pr_paper.csv, pr_standard.csv "
                      "(default: print only)");
  command->add_option("--top", f->k, "Nearest references listed per query in matches.csv")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  command->add_option("--threads", f->threads, "OpenMP threads (0: all)")->capture_default_str();
  BindFlag(*command, "--threads", "SequenceOptions::num_threads");
  AddSequenceFlags(*command, f->sequence);
  AddGroundTruthFlags(*command, f->truth);
  command->callback([f]() { RunSequence(*f); });
}

}  // namespace vprfilter::cli
