// Paired comparison of two methods on the same queries (docs/metrics.md, "Paired comparison").
#include "vprfilter/evaluation/paired_comparison.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>
#include <unordered_set>

#include <fmt/format.h>

#include "evaluation/match_correctness.h"
#include "evaluation/paper_sweep.h"
#include "vprfilter/core/error.h"
#include "vprfilter/evaluation/metrics.h"

namespace vprfilter {
namespace {

constexpr double kNaN = NAN;

double Ratio(int64_t num, int64_t den) {
  return den == 0 ? kNaN : static_cast<double>(num) / static_cast<double>(den);
}

nlohmann::json Value(double v) {
  return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v);
}

// The weighted correct queries (R@1's hits and the paper's TP when everything is accepted) and
// the weighted queries with a true match (R@1's denominator).
struct WeightedCounts {
  int64_t correct = 0, with_match = 0;
};

WeightedCounts CountsOf(const QueryOutcomes& o, const std::vector<int32_t>& weights) {
  WeightedCounts counts;
  for (size_t q = 0; q < o.size(); ++q) {
    counts.correct += o.correct[q] ? weights[q] : 0;
    counts.with_match += o.has_match[q] ? weights[q] : 0;
  }
  return counts;
}

// The observed metrics, with Evaluate's arithmetic.
OutcomeMetrics MetricsOf(const QueryOutcomes& o, const internal::PaperSweep& sweep) {
  const std::vector<int32_t> ones(o.size(), 1);
  const auto n = static_cast<int64_t>(o.size());
  const WeightedCounts counts = CountsOf(o, ones);
  OutcomeMetrics m;
  m.recall_at_1 = Ratio(counts.correct, counts.with_match);
  m.max_f1 = sweep.MaxF1(ones, n);
  m.f1_floor = F1FromRecallAt1(Ratio(counts.correct, n));
  m.max_f1_at_floor = MaxF1AtFloor(m.max_f1, m.f1_floor);
  return m;
}

// SplitMix64 (Steele, Lea, Flood 2014): resample r's stream is a function of (seed, r) alone, which
// makes the bootstrap independent of the thread count and the same on every platform.
class ResampleRng {
 public:
  ResampleRng(uint64_t seed, uint64_t resample) : state_(Mix(seed ^ Mix(resample + kGolden))) {}

  // Uniform in [0, n), n >= 1, without bias (Lemire 2019: multiply, reject the short tail).
  uint64_t Below(uint64_t n) {
    __extension__ using Wide = unsigned __int128;
    Wide product = static_cast<Wide>(Next()) * n;
    if (static_cast<uint64_t>(product) < n) {
      const uint64_t threshold = (0 - n) % n;  // 2^64 mod n
      while (static_cast<uint64_t>(product) < threshold) {
        product = static_cast<Wide>(Next()) * n;
      }
    }
    return static_cast<uint64_t>(product >> 64);
  }

 private:
  static constexpr uint64_t kGolden = 0x9E3779B97F4A7C15ull;
  static uint64_t Mix(uint64_t z) {
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  uint64_t Next() { return Mix(state_ += kGolden); }

  uint64_t state_;
};

// Linear interpolation between order statistics (NumPy's default percentile): h = p (m - 1).
double Quantile(const std::vector<double>& sorted, double p) {
  const double h = p * static_cast<double>(sorted.size() - 1);
  const auto lo = static_cast<size_t>(std::floor(h));
  const size_t hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (h - static_cast<double>(lo)) * (sorted[hi] - sorted[lo]);
}

BootstrapInterval Interval(double delta, const std::vector<double>& resampled, double confidence) {
  BootstrapInterval interval;
  interval.delta = delta;
  std::vector<double> defined;
  for (double v : resampled) {
    if (std::isnan(v)) {
      ++interval.undefined_resamples;
    } else {
      defined.push_back(v);
    }
  }
  if (defined.empty()) {
    interval.lower = interval.upper = kNaN;
    return interval;
  }
  std::sort(defined.begin(), defined.end());
  interval.lower = Quantile(defined, (1 - confidence) / 2);
  interval.upper = Quantile(defined, (1 + confidence) / 2);
  return interval;
}

nlohmann::json MetricsJson(const OutcomeMetrics& m) {
  return {{"recall_at_1", Value(m.recall_at_1)},
          {"max_f1_paper", Value(m.max_f1)},
          {"f1_floor", Value(m.f1_floor)},
          {"max_f1_at_floor", m.max_f1_at_floor}};
}

nlohmann::json IntervalJson(const BootstrapInterval& i) {
  return {{"delta", Value(i.delta)},
          {"lower", Value(i.lower)},
          {"upper", Value(i.upper)},
          {"undefined_resamples", i.undefined_resamples}};
}

}  // namespace

namespace internal {

PaperSweep::PaperSweep(const QueryOutcomes& o) : order_(o.size()), group_end_(o.size()) {
  std::iota(order_.begin(), order_.end(), 0);
  std::sort(order_.begin(), order_.end(),
            [&](int64_t x, int64_t y) { return o.quality[x] < o.quality[y]; });
  for (size_t i = 0; i < order_.size(); ++i) {
    // Equal qualities are accepted together: a curve point only after the last of them.
    group_end_[i] = i + 1 == order_.size() || o.quality[order_[i + 1]] != o.quality[order_[i]];
    quality_.push_back(o.quality[order_[i]]);
    correct_.push_back(o.correct[order_[i]]);
  }
}

double PaperSweep::MaxF1(const std::vector<int32_t>& weights, int64_t total) const {
  int64_t accepted = 0, tp = 0;
  double best = kNaN;
  for (size_t i = 0; i < order_.size(); ++i) {
    const int64_t w = weights[order_[i]];
    accepted += w;
    tp += correct_[i] ? w : 0;
    if (!group_end_[i]) continue;
    const double f1 = internal::F1(Ratio(tp, accepted), Ratio(tp, tp + (total - accepted)));
    if (!std::isnan(f1) && (std::isnan(best) || f1 > best)) best = f1;
  }
  return best;
}

double PaperSweep::ClosedFormMaxF1(const std::vector<int32_t>& weights, int64_t total,
                                   int64_t tp) const {
  if (tp > 0) return 2 * static_cast<double>(tp) / static_cast<double>(total + tp);
  // TP = 0 everywhere: F1 is 0 at a point with precision and recall defined (0 < accepted <
  // total), which exists when the drawn queries hold two different qualities.
  size_t first = 0, last = order_.size();
  while (first < order_.size() && weights[order_[first]] == 0) ++first;
  while (last > first && weights[order_[last - 1]] == 0) --last;
  return first < last && quality_[first] != quality_[last - 1] ? 0 : kNaN;
}

}  // namespace internal

void QueryOutcomes::Check() const {
  const size_t n = queries.size();
  if (correct.size() != n || has_match.size() != n || quality.size() != n) {
    throw Error(
        fmt::format("QueryOutcomes: {} queries but {} correct, {} has_match and {} quality entries",
                    n, correct.size(), has_match.size(), quality.size()));
  }
  std::unordered_set<int64_t> seen;
  for (size_t i = 0; i < n; ++i) {
    if (!seen.insert(queries[i]).second) {
      throw Error(fmt::format("QueryOutcomes: query {} appears twice", queries[i]));
    }
    if (correct[i] && !has_match[i]) {
      throw Error(
          fmt::format("QueryOutcomes: query {} is correct but has no true match", queries[i]));
    }
  }
}

QueryOutcomes QueryOutcomesOf(const std::vector<QueryMatch>& matches, const GroundTruth& truth,
                              const std::vector<int64_t>& query_ids) {
  if (!query_ids.empty() && query_ids.size() != matches.size()) {
    throw Error(fmt::format("QueryOutcomesOf: {} query ids for {} matches", query_ids.size(),
                            matches.size()));
  }
  QueryOutcomes o;
  o.correct = internal::CorrectBestMatches(matches, truth);
  for (size_t i = 0; i < matches.size(); ++i) {
    o.queries.push_back(query_ids.empty() ? static_cast<int64_t>(i) : query_ids[i]);
    o.has_match.push_back(truth.HasMatch(static_cast<int64_t>(i)));
    o.quality.push_back(matches[i].quality);
  }
  o.Check();
  return o;
}

nlohmann::json QueryOutcomesToJson(const QueryOutcomes& o) {
  std::vector<bool> correct(o.correct.begin(), o.correct.end());
  std::vector<bool> has_match(o.has_match.begin(), o.has_match.end());
  return {
      {"query", o.queries}, {"correct", correct}, {"has_match", has_match}, {"quality", o.quality}};
}

std::pair<QueryOutcomes, QueryOutcomes> CommonQueries(const QueryOutcomes& a,
                                                      const QueryOutcomes& b) {
  std::unordered_map<int64_t, size_t> in_b;
  for (size_t i = 0; i < b.size(); ++i) in_b.emplace(b.queries[i], i);
  std::pair<QueryOutcomes, QueryOutcomes> both;
  auto add = [](QueryOutcomes& to, const QueryOutcomes& from, size_t i) {
    to.queries.push_back(from.queries[i]);
    to.correct.push_back(from.correct[i]);
    to.has_match.push_back(from.has_match[i]);
    to.quality.push_back(from.quality[i]);
  };
  for (size_t i = 0; i < a.size(); ++i) {
    const auto it = in_b.find(a.queries[i]);
    if (it == in_b.end()) continue;
    add(both.first, a, i);
    add(both.second, b, it->second);
  }
  return both;
}

OutcomeMetrics OutcomeMetricsOf(const QueryOutcomes& outcomes) {
  outcomes.Check();
  return MetricsOf(outcomes, internal::PaperSweep(outcomes));
}

bool MaxF1AtFloor(double max_f1, double f1_floor) {
  return !std::isnan(max_f1) && !std::isnan(f1_floor) && std::abs(max_f1 - f1_floor) <= 1e-12;
}

void PairedBootstrapOptions::Check() const {
  if (resamples < 1) {
    throw Error(fmt::format("PairedBootstrapOptions::resamples must be >= 1, got {}", resamples));
  }
  if (!(confidence > 0 && confidence < 1)) {
    throw Error(
        fmt::format("PairedBootstrapOptions::confidence must be in (0, 1), got {}", confidence));
  }
  if (num_threads < 0) {
    throw Error(
        fmt::format("PairedBootstrapOptions::num_threads must be >= 0, got {}", num_threads));
  }
}

nlohmann::json PairedBootstrapOptionsToJson(const PairedBootstrapOptions& o) {
  return {{"resamples", o.resamples}, {"confidence", o.confidence}, {"seed", o.seed}};
}

double McNemarExactP(int64_t b, int64_t c) {
  if (b < 0 || c < 0) {
    throw Error(fmt::format("McNemarExactP: counts must be >= 0, got b = {}, c = {}", b, c));
  }
  const int64_t n = b + c, m = std::min(b, c);
  if (2 * m >= n) return 1;  // m = n / 2: P(X <= m) >= 1/2 (also n = 0)
  if (n <= 1000) {
    // Exact terms C(n, k) / 2^n from 2^-n up: every one is a normal double, the sum has the
    // rounding of m products only (so hand-computed cases come out to the last digit or two).
    double term = std::ldexp(1.0, static_cast<int>(-n)), sum = 0;
    for (int64_t k = 0; k <= m; ++k) {
      sum += term;
      term *= static_cast<double>(n - k) / static_cast<double>(k + 1);
    }
    return std::min(1.0, 2 * sum);
  }
  // 2^-n underflows: P(X <= m) = P(X = m) * sum_k P(X = k) / P(X = m), with P(X = m) in log
  // space. Going down from m < n/2 each ratio P(X = k - 1) / P(X = k) = k / (n - k + 1) is below
  // 1, so the sum is stable and short.
  double sum = 0, ratio = 1;
  for (int64_t k = m; k >= 0 && ratio > 1e-17 * sum; --k) {
    sum += ratio;
    ratio *= static_cast<double>(k) / static_cast<double>(n - k + 1);
  }
  const auto dn = static_cast<double>(n), dm = static_cast<double>(m);
  const double log_p_m =
      std::lgamma(dn + 1) - std::lgamma(dm + 1) - std::lgamma(dn - dm + 1) - dn * std::log(2.0);
  return std::min(1.0, std::exp(std::log(2.0) + log_p_m + std::log(sum)));
}

PairedComparison ComparePaired(const QueryOutcomes& a, const QueryOutcomes& b,
                               const PairedBootstrapOptions& options) {
  options.Check();
  a.Check();
  b.Check();
  if (a.queries != b.queries) {
    throw Error(fmt::format(
        "ComparePaired: the two methods must be evaluated on the same queries in the same order "
        "({} and {} queries; see CommonQueries)",
        a.size(), b.size()));
  }
  if (a.size() == 0) throw Error("ComparePaired: no queries to compare");
  const auto n = static_cast<int64_t>(a.size());
  const internal::PaperSweep sweep_a(a), sweep_b(b);
  PairedComparison result;
  result.queries = n;
  result.options = options;
  result.a = MetricsOf(a, sweep_a);
  result.b = MetricsOf(b, sweep_b);
  for (int64_t q = 0; q < n; ++q) {
    result.mcnemar.b += a.correct[q] && !b.correct[q];
    result.mcnemar.c += !a.correct[q] && b.correct[q];
  }
  result.mcnemar.p_value = McNemarExactP(result.mcnemar.b, result.mcnemar.c);

  const int64_t resamples = options.resamples;
  std::vector<double> recall(resamples), f1(resamples);
  const int threads = options.num_threads > 0 ? options.num_threads : omp_get_max_threads();
#pragma omp parallel num_threads(threads)
  {
    std::vector<int32_t> weights(a.size());
#pragma omp for schedule(static)
    for (int64_t r = 0; r < resamples; ++r) {
      std::fill(weights.begin(), weights.end(), 0);
      ResampleRng rng(options.seed, static_cast<uint64_t>(r));
      for (int64_t k = 0; k < n; ++k) ++weights[rng.Below(static_cast<uint64_t>(n))];
      const WeightedCounts ca = CountsOf(a, weights), cb = CountsOf(b, weights);
      recall[r] = Ratio(cb.correct, cb.with_match) - Ratio(ca.correct, ca.with_match);
      f1[r] = sweep_b.ClosedFormMaxF1(weights, n, cb.correct) -
              sweep_a.ClosedFormMaxF1(weights, n, ca.correct);
    }
  }
  result.recall_at_1 =
      Interval(result.b.recall_at_1 - result.a.recall_at_1, recall, options.confidence);
  result.max_f1 = Interval(result.b.max_f1 - result.a.max_f1, f1, options.confidence);
  return result;
}

nlohmann::json PairedComparisonToJson(const PairedComparison& c) {
  return {{"queries", c.queries},
          {"a", MetricsJson(c.a)},
          {"b", MetricsJson(c.b)},
          {"delta_recall_at_1", IntervalJson(c.recall_at_1)},
          {"delta_max_f1_paper", IntervalJson(c.max_f1)},
          {"mcnemar", {{"b", c.mcnemar.b}, {"c", c.mcnemar.c}, {"p_value", c.mcnemar.p_value}}},
          {"bootstrap", PairedBootstrapOptionsToJson(c.options)}};
}

}  // namespace vprfilter
