#include "vprfilter/facade/sequence_evaluation.h"

#include <algorithm>
#include <filesystem>

#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/evaluation/evaluation_outputs.h"

namespace vprfilter {

SequenceEvaluation EvaluateSequences(const Tensor& distances, const SequenceOptions& options,
                                     const std::vector<int64_t>& asked,
                                     const std::vector<int64_t>& row_queries, int64_t num_queries,
                                     const GroundTruthSource& truth, nlohmann::json protocol,
                                     int64_t k, const WarningCallback& warning) {
  if (distances.rank() == 2 && static_cast<int64_t>(row_queries.size()) != distances.dim(0)) {
    throw Error("EvaluateSequences(row_queries) must name the query of every row");
  }
  SequenceEvaluation e;
  // Recall@20 needs the 20 best references whatever `k` lists.
  e.matches = MatchSequences(distances, options, std::max(k, kMaxRecallN));
  const std::vector<int64_t> rows = MatchedQueries(e.matches, asked);
  for (const int64_t r : asked) {
    if (!e.matches[r].matched()) e.unmatched.push_back(row_queries[r]);
  }
  if (rows.empty()) {
    throw Error("sequence matching: none of the " + std::to_string(asked.size()) +
                " queries has a sequence match; nothing to evaluate");
  }
  for (const int64_t r : rows) e.evaluated.push_back(row_queries[r]);
  e.query_matches = ToQueryMatches(e.matches, rows);

  protocol["mode"] = "sequence";
  protocol["sequence"] = SequenceOptionsToJson(options);
  protocol["sequence"]["unmatched_queries"] = "excluded";
  protocol["sequence"]["queries_without_sequence_match"] = e.unmatched;
  protocol["query_indices"] = e.evaluated;
  protocol.erase("window");  // the single-frame quality window; the sequence has its own
  if (truth.kind != GroundTruthKind::kNone) {
    e.truth = LoadEvaluatedGroundTruth(truth, distances.dim(1), num_queries, e.evaluated, warning);
    e.report = Evaluate(e.query_matches, *e.truth);
    e.summary = SummaryJson(*e.report, protocol, e.evaluated);
  } else {
    e.summary = {{"num_references", distances.dim(1)},
                 {"num_queries", e.evaluated.size()},
                 {"protocol", protocol}};
  }
  return e;
}

void WriteSequenceEvaluation(const std::string& dir, const SequenceEvaluation& e, int64_t k) {
  PrepareOutputDir(dir, "sequence output folder");
  const std::filesystem::path d(dir);
  WriteMatchesCsv((d / "matches.csv").string(), e.query_matches, e.evaluated,
                  e.truth ? &*e.truth : nullptr, k);
  if (e.report) {
    WriteEvaluationFiles(dir, e.summary, *e.report);
  } else {
    WriteFileAtomically((d / "summary.json").string(), e.summary.dump(2) + "\n");
  }
}

}  // namespace vprfilter
