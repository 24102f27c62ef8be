#pragma once

// Internal: the greedy loop of method.md section 4, independent of how candidates are evaluated.

#include <cstdint>
#include <vector>

#include "vprfilter/calibration/calibration_types.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/core/tensor.h"

namespace vprfilter::internal {

struct ObjectiveTerms {
  double objective = 0;  // J
  double positive = 0;   // ||v(q) - v(r)||
  double negative = 0;   // mean_k ||v(r) - v(n_k)||
};

// J from the descriptors of one set: rows 0 = query, 1 = reference, 2.. = negatives.
ObjectiveTerms Objective(const float* descriptors, int64_t rows, int64_t length);

class CandidateEvaluator {
 public:
  virtual ~CandidateEvaluator() = default;
  // The state R_k for the following Evaluate calls.
  virtual void SetBase(const std::vector<int64_t>& removed) = 0;
  // s_j = J(R_k + {j}) for every candidate j.
  virtual void Evaluate(const std::vector<int64_t>& candidates, std::vector<double>& scores) = 0;
  // J(R) of an arbitrary selection.
  virtual ObjectiveTerms EvaluateSelection(const std::vector<int64_t>& removed) = 0;
};

// Number of greedy iterations for C channels.
int64_t GreedyIterations(int64_t channels, const SearchOptions& options);

SetResult GreedySearch(CandidateEvaluator& evaluator, int64_t channels,
                       const SearchOptions& options, const IterationCallback& progress);

}  // namespace vprfilter::internal
