#include "sequence_rows.h"

#include <fmt/format.h>

#include "vprfilter/core/error.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/sequence/sequence_json.h"

namespace vprfilter::internal {

std::vector<int64_t> TestSpan(const std::vector<int64_t>& test_queries) {
  std::vector<int64_t> span;
  if (test_queries.empty()) return span;
  for (int64_t q = test_queries.front(); q <= test_queries.back(); ++q) span.push_back(q);
  return span;
}

nlohmann::json SequenceMetrics(const Tensor& span_distances, const std::vector<int64_t>& span,
                               const std::vector<int64_t>& test_queries,
                               const GroundTruth& test_truth, const SequenceOptions& options,
                               QueryOutcomes* outcomes) {
  if (span_distances.dim(0) != static_cast<int64_t>(span.size()) ||
      test_truth.num_queries() != static_cast<int64_t>(test_queries.size())) {
    throw Error("SequenceMetrics: the span distances, span and test truth do not agree");
  }
  const std::vector<SequenceMatch> all = MatchSequences(span_distances, options);
  // Positions of the test queries in the span; the span is consecutive from the first test query.
  std::vector<int64_t> positions;
  for (int64_t q : test_queries) positions.push_back(q - span.front());
  std::vector<int64_t> evaluated_tests, unmatched;
  for (size_t i = 0; i < positions.size(); ++i) {
    if (all[static_cast<size_t>(positions[i])].matched()) {
      evaluated_tests.push_back(static_cast<int64_t>(i));
    } else {
      unmatched.push_back(test_queries[i]);
    }
  }
  if (evaluated_tests.empty()) {
    throw Error(
        fmt::format("sequence matching: no test query gets a match (ds {} over {} query "
                    "frames and {} references)",
                    options.EffectiveDs(), span.size(), span_distances.dim(1)));
  }
  std::vector<int64_t> evaluated_positions;
  for (int64_t i : evaluated_tests) evaluated_positions.push_back(positions[i]);
  const std::vector<QueryMatch> matches = ToQueryMatches(all, evaluated_positions);
  const GroundTruth evaluated_truth = test_truth.Select(evaluated_tests);
  nlohmann::json metrics = MetricsToJson(Evaluate(matches, evaluated_truth));
  if (outcomes) {
    std::vector<int64_t> ids;
    for (int64_t i : evaluated_tests) ids.push_back(test_queries[i]);
    *outcomes = QueryOutcomesOf(matches, evaluated_truth, ids);
  }
  metrics["sequence"] = SequenceOptionsToJson(options);
  metrics["sequence_unmatched"] = unmatched;
  return metrics;
}

}  // namespace vprfilter::internal
