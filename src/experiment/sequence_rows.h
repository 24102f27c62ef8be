#pragma once

// Internal: the sequence-matching (SeqSLAM) twin of an experiment row (docs/experiment.md,
// "Sequence rows").

#include <cstdint>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/tensor.h"
#include "vprfilter/evaluation/ground_truth.h"
#include "vprfilter/evaluation/paired_comparison.h"
#include "vprfilter/sequence/seqslam.h"

namespace vprfilter::internal {

// Every query frame from the first to the last test query, in order: a sequence runs over
// consecutive frames, so frames left out of the test (calibration, dark) still carry it.
std::vector<int64_t> TestSpan(const std::vector<int64_t>& test_queries);

// SeqSLAM on the span x test-reference distances, evaluated (all of evaluate's metrics) on the
// test queries whose sequence gives a match; `test_truth` is the test queries' ground truth (one
// row per test query, in order). Adds "sequence" (the options) and "sequence_unmatched" (the test
// queries without a match, which are left out of the evaluation) to the metrics. `outcomes`, if
// given, receives the evaluated test queries' outcomes, named by their test_queries entry.
nlohmann::json SequenceMetrics(const Tensor& span_distances, const std::vector<int64_t>& span,
                               const std::vector<int64_t>& test_queries,
                               const GroundTruth& test_truth, const SequenceOptions& options,
                               QueryOutcomes* outcomes = nullptr);

}  // namespace vprfilter::internal
