#pragma once

// Sequence matching evaluated like single frames (docs/sequence.md, "Evaluation"): the one path of
// `vprfilter sequence` and of `match --sequence` (its sequence/ folder). Queries without a
// sequence match are left out of the evaluation and named in the protocol.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/callbacks.h"
#include "vprfilter/core/tensor.h"
#include "vprfilter/evaluation/ground_truth_source.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/sequence/seqslam.h"

namespace vprfilter {

struct SequenceEvaluation {
  std::vector<SequenceMatch> matches;      // one per row of the distance matrix
  std::vector<int64_t> evaluated;          // original query indices evaluated, in order
  std::vector<int64_t> unmatched;          // original indices asked for but without a match
  std::vector<QueryMatch> query_matches;   // evaluated[i]'s match as QueryMatch i
  std::optional<GroundTruth> truth;        // over `evaluated`, with a ground truth
  std::optional<EvaluationReport> report;  // with a ground truth
  nlohmann::json summary;                  // what summary.json holds
};

// Matches the sequences of `distances` (queries x references; its rows consecutive frames, row i
// being original query row_queries[i]) and evaluates the rows `asked` (indices into the rows)
// that have a match against `truth` (kNone: no evaluation; its shape is references x
// num_queries). `protocol` is completed with "mode": "sequence", "sequence" (the options,
// "unmatched_queries": "excluded", "queries_without_sequence_match") and "query_indices".
// Error when no asked query has a match.
SequenceEvaluation EvaluateSequences(const Tensor& distances, const SequenceOptions& options,
                                     const std::vector<int64_t>& asked,
                                     const std::vector<int64_t>& row_queries, int64_t num_queries,
                                     const GroundTruthSource& truth, nlohmann::json protocol,
                                     int64_t k, const WarningCallback& warning = {});

// matches.csv (the `k` best references), summary.json and, with a ground truth, pr_paper.csv
// and pr_standard.csv in `dir` (created), each written atomically.
void WriteSequenceEvaluation(const std::string& dir, const SequenceEvaluation& evaluation,
                             int64_t k);

}  // namespace vprfilter
