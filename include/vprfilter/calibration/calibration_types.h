#pragma once

#include <cstdint>
#include <vector>

namespace vprfilter {

// One calibration set (method.md section 4): a query image, its matching reference and the
// negatives, as 0-based indices into the natural-sorted query and reference folders.
struct CalibrationSet {
  int64_t query = 0;
  int64_t reference = 0;
  std::vector<int64_t> negatives;  // hard negative first, then the random ones
};

// One greedy iteration k: the state after removing R_{k+1}.
struct IterationRecord {
  int64_t num_removed = 0;       // |R_{k+1}|
  double objective = 0;          // J(R_{k+1})
  double positive_distance = 0;  // ||v(q) - v(r)|| under R_{k+1}
  double negative_distance = 0;  // mean_k ||v(r) - v(n_k)|| under R_{k+1}
  double best_single = 0;        // max_j s_j = max_j J(R_k + {j}) while choosing B_k
  // Gradient-screened search only (empty otherwise): for each channel removed in this
  // iteration, in removal order, its 0-based rank among the remaining channels by the
  // first-order estimate of s_j (0 = the estimate's best).
  std::vector<int64_t> screen_ranks;
};

// What the search found for one calibration set (or, for aggregate `joint`, the one search on
// the sum of all sets' objectives; `set` is then empty).
struct SetResult {
  CalibrationSet set;
  double objective_unfiltered = 0;         // J({})
  std::vector<int64_t> selected_channels;  // S = R_{best+1}, in removal order
  int64_t best_iteration = 0;              // best k
  std::vector<IterationRecord> curve;      // one record per iteration
  double seconds = 0;                      // wall time of the search
  // R_K, the removal order of every iteration (S is a prefix of it). The search always fills
  // it; files keep it only where the selection is not the search's own (cut validated, joint).
  std::vector<int64_t> removal_order;
  // Cut `validated` only (empty / -1 otherwise): validation[k] = mean of J(R_{k+1}) over the
  // other calibration sets' images, one per iteration of `curve`; own_best_iteration: the
  // iteration the set's own score chose (best_iteration is the one with the best validation);
  // validation_seconds: the cut's wall time.
  std::vector<double> validation;
  int64_t own_best_iteration = -1;
  double validation_seconds = 0;
};

}  // namespace vprfilter
