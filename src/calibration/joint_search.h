#pragma once

// Internal: the joint search (aggregate joint): one greedy search on the sum of several sets'
// objectives, from any per-set candidate evaluators.

#include <functional>
#include <vector>

#include "greedy_search.h"
#include "vprfilter/calibration/filter_search.h"

namespace vprfilter::internal {

// J summed over several sets (aggregate joint). `select(i)` makes set i's evaluator current and
// returns it; the sets are evaluated in order 0, 1, ..., so sums are reproducible. Keeps each
// set's terms of the last EvaluateSelection, max_j s_ij of the last Evaluate, and its time.
class SummedEvaluator : public CandidateEvaluator {
 public:
  using Select = std::function<CandidateEvaluator&(size_t set)>;
  SummedEvaluator(size_t sets, Select select);
  void SetBase(const std::vector<int64_t>& removed) override { base_ = removed; }
  void Evaluate(const std::vector<int64_t>& candidates, std::vector<double>& scores) override;
  ObjectiveTerms EvaluateSelection(const std::vector<int64_t>& removed) override;

  const std::vector<ObjectiveTerms>& last_terms() const { return terms_; }
  const std::vector<double>& last_best_single() const { return best_single_; }
  const std::vector<double>& seconds() const { return seconds_; }

 private:
  size_t sets_;
  Select select_;
  std::vector<int64_t> base_;
  std::vector<ObjectiveTerms> terms_;
  std::vector<double> best_single_, seconds_;
};

// The joint search over `sets.size()` sets, `select(i)` giving set i's evaluator: the greedy
// search on the sum of their objectives, then the per-set records along its removal order.
// `screen`: the summed estimates of FilterSearchOptions::search kScreened (required then).
JointSearchResult JointGreedySearch(const SummedEvaluator::Select& select, int64_t channels,
                                    const FilterSearchOptions& options,
                                    const std::vector<CalibrationSet>& sets,
                                    const JointSearchHooks& hooks,
                                    CandidateScreen* screen = nullptr);

}  // namespace vprfilter::internal
