#pragma once

// Internal: the paper's max F1 (docs/metrics.md) on queries with multiplicities, as the paired
// bootstrap resamples them.

#include <cstdint>
#include <vector>

#include "vprfilter/evaluation/paired_comparison.h"

namespace vprfilter::internal {

class PaperSweep {
 public:
  // Sorts the queries by quality once; every call below is one pass over them.
  explicit PaperSweep(const QueryOutcomes& outcomes);

  // The exact sweep with the arithmetic of PaperPrCurve + SetMaxF1, so that all-ones weights give
  // its max_f1 to the bit. weights[q] is the multiplicity of query q, `total` their sum.
  double MaxF1(const std::vector<int32_t>& weights, int64_t total) const;

  // The same value from the closed form: every rejected query is a false negative, so at every
  // threshold TP + FP + FN = total and F1 = 2 TP / (total + TP), largest where TP is (accept
  // everything). `tp` is the weighted number of correct queries. With tp = 0 it is 0 when two
  // qualities are drawn (a point with 0 < accepted < total) and NaN otherwise (0/0 recall).
  // Differs from MaxF1 by rounding only; what the resamples use (no division per point).
  double ClosedFormMaxF1(const std::vector<int32_t>& weights, int64_t total, int64_t tp) const;

 private:
  std::vector<int64_t> order_;   // query positions by ascending quality
  std::vector<double> quality_;  // in that order
  std::vector<char> group_end_, correct_;
};

}  // namespace vprfilter::internal
