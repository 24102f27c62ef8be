#pragma once

// Paired comparison of two methods evaluated on the same queries (docs/metrics.md, "Paired
// comparison"): the change in Recall@1 and in the paper's max F1 with a paired-bootstrap interval,
// and the exact McNemar test on Recall@1.

#include <cstdint>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/evaluation/ground_truth.h"
#include "vprfilter/evaluation/place_matching.h"

namespace vprfilter {

// What the comparison needs of one evaluated query: enough to recompute Recall@1 and the paper's
// max F1 on any resample of the queries. All vectors have one entry per query.
struct QueryOutcomes {
  std::vector<int64_t> queries;  // identifiers that pair two methods (e.g. original indices)
  std::vector<char> correct;     // the best match is a true match (R@1 hit, paper TP if accepted)
  std::vector<char> has_match;   // the query has a true match (R@1's denominator)
  std::vector<double> quality;   // the best match's quality (the paper PR threshold)

  size_t size() const { return queries.size(); }
  // Error when the vectors differ in length, an id repeats, or a query without a true match is
  // marked correct.
  void Check() const;
};

// The outcomes of `matches` against `truth` (the checks of Evaluate); query i is named
// query_ids[i] (empty: i).
QueryOutcomes QueryOutcomesOf(const std::vector<QueryMatch>& matches, const GroundTruth& truth,
                              const std::vector<int64_t>& query_ids = {});

// {"query", "correct", "has_match", "quality"}: one list each.
nlohmann::json QueryOutcomesToJson(const QueryOutcomes& outcomes);

// Both outcomes restricted to the queries they share, in the order of `a` (the evaluated queries
// of two sequence rows may differ).
std::pair<QueryOutcomes, QueryOutcomes> CommonQueries(const QueryOutcomes& a,
                                                      const QueryOutcomes& b);

// The metrics of Evaluate that a comparison resamples, recomputed from the outcomes (equal to
// Evaluate's recall_at_1, max_f1_paper and f1_floor for the same matches).
struct OutcomeMetrics {
  double recall_at_1 = 0;        // correct / queries with a true match (NaN when none has one)
  double max_f1 = 0;             // the paper's max F1 (exact sweep over the qualities)
  double f1_floor = 0;           // 2a / (1 + a), a = correct / all queries: accepting every query
  bool max_f1_at_floor = false;  // MaxF1AtFloor(max_f1, f1_floor)
};
OutcomeMetrics OutcomeMetricsOf(const QueryOutcomes& outcomes);

// True when the paper's max F1 is its accept-everything floor (to 1e-12): the PR curve then says
// nothing that Recall@1 does not. False when either is NaN.
bool MaxF1AtFloor(double max_f1, double f1_floor);

struct PairedBootstrapOptions {
  int64_t resamples = 10000;  // bootstrap resamples of the queries (>= 1)
  double confidence = 0.95;   // coverage of the percentile interval, in (0, 1)
  // The resamples depend on (seed, resample index) only, so the interval is the same for any
  // number of threads.
  uint64_t seed = 1;
  int num_threads = 0;  // OpenMP threads (0: OpenMP's default)

  // Error naming the field for resamples < 1, a confidence outside (0, 1), num_threads < 0.
  void Check() const;
};

// {"resamples", "confidence", "seed"} (num_threads changes no result and is not recorded).
nlohmann::json PairedBootstrapOptionsToJson(const PairedBootstrapOptions& options);

// The observed change B - A of a metric and its percentile interval over the resamples.
struct BootstrapInterval {
  double delta = 0;             // on the queries themselves (NaN when the metric is 0/0 for A or B)
  double lower = 0, upper = 0;  // NaN when no resample defines the change
  int64_t undefined_resamples = 0;  // resamples where the change is 0/0 (left out)
};

// Exact McNemar test on the discordant pairs of R@1 (the usual names b and c).
struct McNemarTest {
  int64_t b = 0;       // queries only A gets right
  int64_t c = 0;       // queries only B gets right
  double p_value = 1;  // McNemarExactP(b, c)
};

// Two-sided exact McNemar p-value: min(1, 2 P(X <= min(b, c))), X ~ Binomial(b + c, 1/2); 1 when
// b + c = 0. Computed in log space, so it neither overflows nor underflows for large counts.
double McNemarExactP(int64_t b, int64_t c);

struct PairedComparison {
  int64_t queries = 0;  // paired queries
  OutcomeMetrics a, b;
  BootstrapInterval recall_at_1;  // R@1(B) - R@1(A)
  BootstrapInterval max_f1;       // max F1 (paper) of B minus that of A
  McNemarTest mcnemar;
  PairedBootstrapOptions options;
};

// Compares B against A: `a` and `b` must name the same queries in the same order (Error
// otherwise; see CommonQueries) and hold at least one. Every resample draws the queries with
// replacement and is applied to both methods alike. O(resamples x queries) after one sort.
PairedComparison ComparePaired(const QueryOutcomes& a, const QueryOutcomes& b,
                               const PairedBootstrapOptions& options = {});

// {"queries", "a", "b" (each {"recall_at_1", "max_f1_paper", "f1_floor", "max_f1_at_floor"}),
//  "delta_recall_at_1", "delta_max_f1_paper" (each {"delta", "lower", "upper",
//  "undefined_resamples"}), "mcnemar" {"b", "c", "p_value"}, "bootstrap" (the options)}; NaN as
// null.
nlohmann::json PairedComparisonToJson(const PairedComparison& comparison);

}  // namespace vprfilter
