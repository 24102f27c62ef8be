#include "greedy_search.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {

ObjectiveTerms Objective(const float* d, int64_t rows, int64_t length) {
  auto distance = [&](int64_t a, int64_t b) {
    double sum = 0;
    const float* x = d + a * length;
    const float* y = d + b * length;
    for (int64_t i = 0; i < length; ++i) {
      const double diff = static_cast<double>(x[i]) - y[i];
      sum += diff * diff;
    }
    return std::sqrt(sum);
  };
  ObjectiveTerms t;
  t.positive = distance(0, 1);
  for (int64_t n = 2; n < rows; ++n) t.negative += distance(1, n);
  t.negative /= static_cast<double>(rows - 2);
  t.objective = t.negative - t.positive;
  return t;
}

int64_t GreedyIterations(int64_t channels, const SearchOptions& options) {
  if (options.batch_size < 1) {
    throw Error("SearchOptions::batch_size must be >= 1, got " +
                std::to_string(options.batch_size));
  }
  if (!(options.cap > 0 && options.cap <= 1)) {
    throw Error(fmt::format("SearchOptions::cap must be in (0, 1], got {}", options.cap));
  }
  const int64_t cap = static_cast<int64_t>(std::floor(options.cap * channels));
  if (cap < options.batch_size) {
    throw Error("SearchOptions::cap " + std::to_string(options.cap) + " allows " +
                std::to_string(cap) + " of the " + std::to_string(channels) + " maps of '" +
                options.filter_layer + "', fewer than SearchOptions::batch_size " +
                std::to_string(options.batch_size));
  }
  return cap / options.batch_size;
}

SetResult GreedySearch(CandidateEvaluator& evaluator, int64_t channels,
                       const SearchOptions& options, const IterationCallback& progress) {
  const auto start = std::chrono::steady_clock::now();
  const int64_t iterations = GreedyIterations(channels, options);
  SetResult result;
  result.objective_unfiltered = evaluator.EvaluateSelection({}).objective;

  std::vector<int64_t> removed;
  std::vector<bool> is_removed(channels, false);
  std::vector<double> scores;
  std::vector<double> score_of_iteration;
  for (int64_t k = 0; k < iterations; ++k) {
    std::vector<int64_t> candidates;
    for (int64_t j = 0; j < channels; ++j) {
      if (!is_removed[j]) candidates.push_back(j);
    }
    evaluator.SetBase(removed);
    evaluator.Evaluate(candidates, scores);
    // The b largest s_j; ties go to the lower channel index.
    std::vector<size_t> order(candidates.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return scores[a] > scores[b]; });
    IterationRecord record;
    record.best_single = scores[order[0]];
    for (int64_t i = 0; i < options.batch_size; ++i) {
      const int64_t j = candidates[order[i]];
      removed.push_back(j);
      is_removed[j] = true;
    }
    const ObjectiveTerms terms = evaluator.EvaluateSelection(removed);
    record.num_removed = static_cast<int64_t>(removed.size());
    record.objective = terms.objective;
    record.positive_distance = terms.positive;
    record.negative_distance = terms.negative;
    result.curve.push_back(record);
    score_of_iteration.push_back(options.score == ScoreMode::kTrue ? record.objective
                                                                   : record.best_single);
    if (progress) progress(k + 1, iterations);
  }
  // The earliest iteration with the best score; R_0 = {} is never chosen.
  result.best_iteration = std::max_element(score_of_iteration.begin(), score_of_iteration.end()) -
                          score_of_iteration.begin();
  result.selected_channels.assign(
      removed.begin(), removed.begin() + (result.best_iteration + 1) * options.batch_size);
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace vprfilter::internal
