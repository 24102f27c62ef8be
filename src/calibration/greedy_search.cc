#include "greedy_search.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {

double CosineTripletDistance(double norm_a, double norm_b, double dot) {
  // cos = 0 for a zero descriptor, as InverseRowNorms makes it for matching.
  const double cosine = norm_a > 0 && norm_b > 0 ? dot / std::sqrt(norm_a * norm_b) : 0.0;
  return std::sqrt(std::max(0.0, 2.0 - 2.0 * cosine));
}

ObjectiveTerms TripletObjective(SearchObjective kind, const float* d, int64_t rows,
                                int64_t length) {
  auto euclidean = [&](int64_t a, int64_t b) {
    double sum = 0;
    const float* x = d + a * length;
    const float* y = d + b * length;
    for (int64_t i = 0; i < length; ++i) {
      const double diff = static_cast<double>(x[i]) - y[i];
      sum += diff * diff;
    }
    return std::sqrt(sum);
  };
  auto dot = [&](int64_t a, int64_t b) {
    double sum = 0;
    const float* x = d + a * length;
    const float* y = d + b * length;
    for (int64_t i = 0; i < length; ++i) sum += static_cast<double>(x[i]) * y[i];
    return sum;
  };
  std::vector<double> norms;
  if (kind == SearchObjective::kCosine) {
    for (int64_t r = 0; r < rows; ++r) norms.push_back(dot(r, r));
  }
  auto distance = [&](int64_t a, int64_t b) {
    if (kind == SearchObjective::kEuclidean) return euclidean(a, b);
    return CosineTripletDistance(norms[a], norms[b], dot(a, b));
  };
  ObjectiveTerms t;
  t.positive = distance(0, 1);
  for (int64_t n = 2; n < rows; ++n) t.negative += distance(1, n);
  t.negative /= static_cast<double>(rows - 2);
  t.objective = t.negative - t.positive;
  return t;
}

int64_t GreedyIterations(int64_t channels, const FilterSearchOptions& options) {
  if (options.batch_size < 1) {
    throw Error("FilterSearchOptions::batch_size must be >= 1, got " +
                std::to_string(options.batch_size));
  }
  if (!(options.cap > 0 && options.cap <= 1)) {
    throw Error(fmt::format("FilterSearchOptions::cap must be in (0, 1], got {}", options.cap));
  }
  if (options.search == SearchMode::kScreened && options.screen < options.batch_size) {
    throw Error(fmt::format(
        "FilterSearchOptions::screen must be at least FilterSearchOptions::batch_size {}, got {}",
        options.batch_size, options.screen));
  }
  const int64_t cap = static_cast<int64_t>(std::floor(options.cap * channels));
  if (cap < options.batch_size) {
    throw Error("FilterSearchOptions::cap " + std::to_string(options.cap) + " allows " +
                std::to_string(cap) + " of the " + std::to_string(channels) + " maps of '" +
                options.filter_layer + "', fewer than FilterSearchOptions::batch_size " +
                std::to_string(options.batch_size));
  }
  return cap / options.batch_size;
}

int64_t BestIteration(const std::vector<double>& scores) {
  if (scores.empty()) throw Error("no greedy iteration to choose from");
  return std::max_element(scores.begin(), scores.end()) - scores.begin();
}

std::vector<double> IterationScores(const std::vector<IterationRecord>& curve, ScoreMode mode) {
  std::vector<double> scores;
  for (const IterationRecord& r : curve) {
    scores.push_back(mode == ScoreMode::kTrue ? r.objective : r.best_single);
  }
  return scores;
}

SetResult GreedySearch(CandidateEvaluator& evaluator, int64_t channels,
                       const FilterSearchOptions& options, const GreedyHooks& hooks) {
  const auto start = std::chrono::steady_clock::now();
  const int64_t iterations = GreedyIterations(channels, options);
  GreedyState state;
  if (hooks.resume) {
    state = *hooks.resume;
    if (static_cast<int64_t>(state.curve.size()) > iterations ||
        state.removed.size() != state.curve.size() * options.batch_size) {
      throw Error("the greedy state to resume does not fit the search's options");
    }
  } else {
    state.objective_unfiltered = evaluator.EvaluateSelection({}).objective;
  }
  const double seconds_before = state.seconds;
  auto elapsed = [&] {
    return seconds_before +
           std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  if (!hooks.resume && hooks.after_step) {
    state.seconds = elapsed();
    hooks.after_step(state);
  }

  const bool screened = options.search == SearchMode::kScreened;
  if (screened && hooks.screen == nullptr) {
    throw Error("the gradient-screened search needs the screen's estimates");
  }
  std::vector<bool> is_removed(channels, false);
  for (int64_t j : state.removed) is_removed.at(j) = true;
  std::vector<double> scores;
  const int64_t first = static_cast<int64_t>(state.curve.size());
  for (int64_t k = first; k < iterations; ++k) {
    if (hooks.stop_after >= 0 && k - first >= hooks.stop_after) break;
    std::vector<int64_t> candidates;
    for (int64_t j = 0; j < channels; ++j) {
      if (!is_removed[j]) candidates.push_back(j);
    }
    // Screened: rank[j] = j's place by the estimate; the best `screen` are evaluated, in
    // channel order so that ties still go to the lower index.
    std::vector<int64_t> rank;
    if (screened) {
      const std::vector<double> estimates = hooks.screen->Estimate(state.removed);
      std::vector<int64_t> by_estimate = candidates;
      std::stable_sort(by_estimate.begin(), by_estimate.end(),
                       [&](int64_t a, int64_t b) { return estimates[a] > estimates[b]; });
      rank.assign(channels, -1);
      for (size_t i = 0; i < by_estimate.size(); ++i) rank[by_estimate[i]] = i;
      if (static_cast<int64_t>(by_estimate.size()) > options.screen) {
        by_estimate.resize(options.screen);
        std::sort(by_estimate.begin(), by_estimate.end());
        candidates = std::move(by_estimate);
      }
    }
    evaluator.SetBase(state.removed);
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
      state.removed.push_back(j);
      is_removed[j] = true;
      if (screened) record.screen_ranks.push_back(rank[j]);
    }
    const ObjectiveTerms terms = evaluator.EvaluateSelection(state.removed);
    record.num_removed = static_cast<int64_t>(state.removed.size());
    record.objective = terms.objective;
    record.positive_distance = terms.positive;
    record.negative_distance = terms.negative;
    state.curve.push_back(record);
    if (hooks.after_step) {
      state.seconds = elapsed();
      hooks.after_step(state);
    }
    if (hooks.progress) hooks.progress(k + 1, iterations);
  }
  SetResult result;
  result.objective_unfiltered = state.objective_unfiltered;
  result.curve = state.curve;
  result.removal_order = state.removed;
  if (result.curve.empty()) throw Error("the greedy search stopped before its first iteration");
  // The earliest iteration with the best score; R_0 = {} is never chosen.
  result.best_iteration = BestIteration(IterationScores(result.curve, options.score));
  result.selected_channels.assign(
      state.removed.begin(),
      state.removed.begin() + (result.best_iteration + 1) * options.batch_size);
  result.seconds = elapsed();
  return result;
}

}  // namespace vprfilter::internal
