#pragma once

// Internal: the greedy loop of method.md section 4, independent of how candidates are evaluated.

#include <cstdint>
#include <functional>
#include <vector>

#include "vprfilter/calibration/calibration_types.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/core/tensor.h"

namespace vprfilter::internal {

struct ObjectiveTerms {
  double objective = 0;  // J
  double positive = 0;   // d(v(q), v(r))
  double negative = 0;   // mean_k d(v(r), v(n_k))
};

// J from the descriptors of one set: rows 0 = query, 1 = reference, 2.. = negatives. d is the
// Euclidean distance of the descriptors (kEuclidean) or of their L2-normalised forms (kCosine:
// sqrt(2 - 2 cos), a zero descriptor at sqrt(2) from everything, as matching's cosine distance
// puts it at 1).
ObjectiveTerms TripletObjective(SearchObjective kind, const float* descriptors, int64_t rows,
                                int64_t length);

// kCosine's d from squared norms and the dot product (accumulated in double).
double CosineTripletDistance(double norm_a, double norm_b, double dot);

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

// Estimates of s_j for the gradient-screened search.
class CandidateScreen {
 public:
  virtual ~CandidateScreen() = default;
  // An estimate of s_j = J(R + {j}) for every channel j of the filter layer (R = removed; the
  // values of removed channels are not used).
  virtual std::vector<double> Estimate(const std::vector<int64_t>& removed) = 0;
};

// Number of greedy iterations for C channels.
int64_t GreedyIterations(int64_t channels, const FilterSearchOptions& options);

// The search after some iterations: what a resumed search continues from.
struct GreedyState {
  double objective_unfiltered = 0;     // J({})
  std::vector<int64_t> removed;        // R_k
  std::vector<IterationRecord> curve;  // iterations 0 .. k-1
  double seconds = 0;                  // wall time so far
};

struct GreedyHooks {
  IterationCallback progress;
  const GreedyState* resume = nullptr;  // continue from this state instead of R_0 = {}
  // Called after J({}) (with an empty curve) and after every iteration.
  std::function<void(const GreedyState&)> after_step;
  // Stop after this many iterations in this call (-1: never); the result is then the state's.
  int64_t stop_after = -1;
  // FilterSearchOptions::search kScreened: the estimates that choose the
  // FilterSearchOptions::screen candidates evaluated exactly (required then).
  CandidateScreen* screen = nullptr;
};

// The earliest iteration with the largest score (method.md section 4).
int64_t BestIteration(const std::vector<double>& scores);
// score(k) of every record for `mode`.
std::vector<double> IterationScores(const std::vector<IterationRecord>& curve, ScoreMode mode);

SetResult GreedySearch(CandidateEvaluator& evaluator, int64_t channels,
                       const FilterSearchOptions& options, const GreedyHooks& hooks = {});

}  // namespace vprfilter::internal
