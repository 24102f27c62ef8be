// vprfilter sequence: SeqSLAM sequence matching (docs/sequence.md) on a distance matrix, evaluated
// like `evaluate` (same summary.json metrics, plus matches.csv).

#include <filesystem>
#include <optional>

#include <fmt/format.h>

#include "commands.h"
#include "ground_truth_options.h"
#include "option_binding.h"
#include "sequence_options.h"
#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/evaluation/evaluation_outputs.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/sequence/seqslam.h"

namespace vprfilter::cli {
namespace {

struct SequenceCommandFlags {
  std::string distances, out;
  int64_t top = 20;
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
  f.truth.Validate();
  SequenceOptions options = f.sequence.ToOptions();
  options.num_threads = f.threads;
  const Tensor all = ReadNpy(f.distances);
  if (all.rank() != 2) {
    throw Error("--distances " + f.distances + ": expected a queries x references matrix, got " +
                ShapeToString(all.shape()));
  }
  const int64_t num_queries = all.dim(0), num_references = all.dim(1);
  // The whole stream is searched (a sequence needs its neighbours); --queries only picks which
  // queries are evaluated. Queries without a match cannot be evaluated and are left out.
  const std::vector<int64_t> asked = f.truth.QueryIndices(num_queries);
  const int64_t top = std::max<int64_t>(f.top, 20);  // Recall@20 needs 20 references
  const std::vector<SequenceMatch> sequences = MatchSequences(all, options, top);
  const std::vector<int64_t> evaluated = MatchedQueries(sequences, asked);
  std::vector<int64_t> unmatched;
  for (const int64_t q : asked) {
    if (!sequences[q].matched()) unmatched.push_back(q);
  }
  if (evaluated.empty()) throw Error("no query has a sequence match; nothing to evaluate");
  const std::vector<QueryMatch> matches = ToQueryMatches(sequences, evaluated);
  const std::optional<GroundTruth> truth = f.truth.Load(num_references, num_queries, evaluated);

  nlohmann::json protocol = f.truth.ProtocolJson(evaluated);
  protocol.erase("window");  // the sequence's own window is in "sequence"
  protocol["mode"] = "sequence";
  protocol["sequence"] = SequenceProtocolJson(options);
  protocol["sequence"]["unmatched_queries"] = "excluded";
  protocol["sequence"]["queries_without_sequence_match"] = unmatched;
  protocol["sources"] = {{"distances", f.distances}};
  protocol["filter"] = nullptr;
  fmt::print("sequence matching ({} placement, ds {}): {} of {} queries matched\n",
             ToString(options.placement), options.EffectiveDs(), evaluated.size(), asked.size());
  if (!unmatched.empty()) {
    fmt::print("not evaluated (no sequence match): {}\n", Ranges(unmatched));
  }
  std::optional<EvaluationReport> report;
  if (truth) {
    report = Evaluate(matches, *truth);
    fmt::print("{}", FormatMetrics(*report));
  }
  if (f.out.empty()) return;
  PrepareOutputDir(f.out, "--out");
  const std::filesystem::path dir(f.out);
  WriteMatchesCsv((dir / "matches.csv").string(), matches, evaluated, truth ? &*truth : nullptr,
                  f.top);
  if (report) {
    WriteEvaluationFiles(f.out, SummaryJson(*report, protocol, evaluated), *report);
  } else {
    const nlohmann::json summary = {{"num_references", num_references},
                                    {"num_queries", evaluated.size()},
                                    {"protocol", protocol}};
    WriteFileAtomically((dir / "summary.json").string(), summary.dump(2) + "\n");
  }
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
  command->add_option("--top", f->top, "Nearest references listed per query in matches.csv")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  command->add_option("--threads", f->threads, "OpenMP threads (0: all)")->capture_default_str();
  BindFlag(*command, "--threads", "SequenceOptions::num_threads");
  AddSequenceFlags(*command, f->sequence);
  AddGroundTruthFlags(*command, f->truth);
  command->callback([f]() { RunSequence(*f); });
}

}  // namespace vprfilter::cli
