#include "vprfilter/evaluation/paired_comparison.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "evaluation/paper_sweep.h"
#include "vprfilter/core/error.h"
#include "vprfilter/evaluation/metrics.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;

// Outcomes of `correct.size()` queries named 0..n-1, every one with a true match.
QueryOutcomes Outcomes(const std::vector<char>& correct, std::vector<double> quality = {}) {
  QueryOutcomes o;
  for (size_t i = 0; i < correct.size(); ++i) o.queries.push_back(static_cast<int64_t>(i));
  o.correct = correct;
  o.has_match.assign(correct.size(), 1);
  if (quality.empty()) {
    for (size_t i = 0; i < correct.size(); ++i) quality.push_back(0.05 * static_cast<double>(i));
  }
  o.quality = std::move(quality);
  return o;
}

// The hand-computed case: 10 queries, A right on query 0 only, B right on queries 1..8; query 9
// both wrong. Discordant: b = 1 (query 0), c = 8 (queries 1..8). P(X <= 1), X ~ Bin(9, 1/2), is
// (1 + 9) / 512, so p = 20 / 512 = 0.0390625. R@1: 0.1 and 0.8.
QueryOutcomes HandA() { return Outcomes({1, 0, 0, 0, 0, 0, 0, 0, 0, 0}); }
QueryOutcomes HandB() { return Outcomes({0, 1, 1, 1, 1, 1, 1, 1, 1, 0}); }

TEST(McNemar, HandComputedValues) {
  EXPECT_DOUBLE_EQ(McNemarExactP(1, 8), 20.0 / 512);
  EXPECT_DOUBLE_EQ(McNemarExactP(8, 1), 20.0 / 512);  // symmetric
  EXPECT_DOUBLE_EQ(McNemarExactP(0, 4), 2.0 / 16);
  EXPECT_DOUBLE_EQ(McNemarExactP(1, 5), 2.0 * 7 / 64);
  EXPECT_DOUBLE_EQ(McNemarExactP(2, 10), 2.0 * (1 + 12 + 66) / 4096);
  EXPECT_EQ(McNemarExactP(0, 0), 1.0);  // no discordant pair
  EXPECT_EQ(McNemarExactP(0, 1), 1.0);  // 2 * 1/2
  EXPECT_EQ(McNemarExactP(3, 3), 1.0);
  EXPECT_EQ(McNemarExactP(4, 5), 1.0);  // 2 * P(X <= 4) > 1, capped
  EXPECT_THROW(McNemarExactP(-1, 2), Error);
}

// min(1, 2 P(X <= b)), X ~ Bin(b + c, 1/2), summed exactly in long double (its range holds 2^-n).
double LongDoubleP(int64_t b, int64_t c) {
  const int64_t n = b + c;
  long double term = std::pow(0.5L, static_cast<long double>(n)), sum = 0;
  for (int64_t k = 0; k <= std::min(b, c); ++k) {
    sum += term;
    term *= static_cast<long double>(n - k) / static_cast<long double>(k + 1);
  }
  return static_cast<double>(std::min(1.0L, 2 * sum));
}

TEST(McNemar, LargeCountsNeitherOverflowNorUnderflow) {
  EXPECT_DOUBLE_EQ(McNemarExactP(0, 1000), std::ldexp(1.0, -999));
  // Both sides of the switch to log space (b + c > 1000) and far beyond it.
  for (const auto& [b, c] : std::vector<std::pair<int64_t, int64_t>>{
           {170, 230}, {450, 550}, {450, 551}, {600, 800}, {3000, 3300}, {7000, 7400}}) {
    const double expected = LongDoubleP(b, c);
    ASSERT_GT(expected, 0) << b << " " << c;
    EXPECT_NEAR(McNemarExactP(b, c) / expected, 1.0, 1e-10) << b << " " << c;
    EXPECT_EQ(McNemarExactP(c, b), McNemarExactP(b, c));
  }
  // Below the smallest double: 0, not NaN.
  EXPECT_EQ(McNemarExactP(0, 5000), 0.0);
}

TEST(PairedComparison, HandComputedCase) {
  const PairedComparison r = ComparePaired(HandA(), HandB());
  EXPECT_EQ(r.queries, 10);
  EXPECT_EQ(r.mcnemar.b, 1);
  EXPECT_EQ(r.mcnemar.c, 8);
  EXPECT_DOUBLE_EQ(r.mcnemar.p_value, 20.0 / 512);
  EXPECT_DOUBLE_EQ(r.a.recall_at_1, 0.1);
  EXPECT_DOUBLE_EQ(r.b.recall_at_1, 0.8);
  EXPECT_DOUBLE_EQ(r.recall_at_1.delta, 0.7);
  // Paper max F1 = 2 TP / (Q + TP) at accept-everything: 2/11 and 16/18.
  EXPECT_DOUBLE_EQ(r.a.max_f1, 2.0 / 11);
  EXPECT_DOUBLE_EQ(r.b.max_f1, 16.0 / 18);
  EXPECT_DOUBLE_EQ(r.max_f1.delta, 16.0 / 18 - 2.0 / 11);
  EXPECT_TRUE(r.a.max_f1_at_floor);
  EXPECT_TRUE(r.b.max_f1_at_floor);
  // The observed change lies inside its interval, and the interval excludes 0 here.
  EXPECT_LE(r.recall_at_1.lower, r.recall_at_1.delta);
  EXPECT_GE(r.recall_at_1.upper, r.recall_at_1.delta);
  EXPECT_GT(r.recall_at_1.lower, 0);
  EXPECT_LE(r.max_f1.lower, r.max_f1.delta);
  EXPECT_GE(r.max_f1.upper, r.max_f1.delta);
  // A resample of only query 0 gives -1, one of only queries 1..8 gives +1.
  EXPECT_GE(r.recall_at_1.lower, -1);
  EXPECT_LE(r.recall_at_1.upper, 1);
  EXPECT_EQ(r.recall_at_1.undefined_resamples, 0);
  EXPECT_EQ(r.options.resamples, 10000);
}

TEST(PairedComparison, IdenticalMethodsGiveZeroAndAPointInterval) {
  const QueryOutcomes a = HandB();
  const PairedComparison r = ComparePaired(a, a);
  EXPECT_EQ(r.recall_at_1.delta, 0);
  EXPECT_EQ(r.recall_at_1.lower, 0);
  EXPECT_EQ(r.recall_at_1.upper, 0);
  EXPECT_EQ(r.max_f1.delta, 0);
  EXPECT_EQ(r.max_f1.lower, 0);
  EXPECT_EQ(r.max_f1.upper, 0);
  EXPECT_EQ(r.mcnemar.b + r.mcnemar.c, 0);
  EXPECT_EQ(r.mcnemar.p_value, 1);
}

TEST(PairedComparison, AlwaysBetterGivesThatChangeOnEveryResample) {
  // A wrong everywhere, B right everywhere: every resample has delta R@1 = 1.
  const PairedComparison r =
      ComparePaired(Outcomes({0, 0, 0, 0, 0, 0}), Outcomes({1, 1, 1, 1, 1, 1}));
  EXPECT_EQ(r.recall_at_1.lower, 1);
  EXPECT_EQ(r.recall_at_1.upper, 1);
  // Paper max F1: A has TP = 0 everywhere (0, from the partial points), B 2Q / 2Q = 1.
  EXPECT_EQ(r.a.max_f1, 0);
  EXPECT_EQ(r.max_f1.lower, 1);
  EXPECT_EQ(r.max_f1.upper, 1);
}

// Random outcomes with ties in quality and queries without a true match.
QueryOutcomes RandomOutcomes(std::mt19937_64& rng, int64_t n) {
  QueryOutcomes o;
  for (int64_t q = 0; q < n; ++q) {
    o.queries.push_back(q);
    const bool has = rng() % 5 != 0;
    o.has_match.push_back(has);
    o.correct.push_back(has && rng() % 3 != 0);
    o.quality.push_back(static_cast<double>(rng() % 20) / 20);
  }
  return o;
}

TEST(PairedComparison, DeterministicForASeedAndAnyThreadCount) {
  std::mt19937_64 rng(7);
  const QueryOutcomes a = RandomOutcomes(rng, 150), b = RandomOutcomes(rng, 150);
  PairedBootstrapOptions one;
  one.resamples = 2000;
  one.num_threads = 1;
  PairedBootstrapOptions two = one;
  two.num_threads = 2;
  const PairedComparison r1 = ComparePaired(a, b, one), r2 = ComparePaired(a, b, two);
  EXPECT_EQ(PairedComparisonToJson(r1), PairedComparisonToJson(r2));
  EXPECT_EQ(PairedComparisonToJson(r1), PairedComparisonToJson(ComparePaired(a, b, one)));
  PairedBootstrapOptions other = one;
  other.seed = 2;
  const PairedComparison r3 = ComparePaired(a, b, other);
  EXPECT_EQ(r3.recall_at_1.delta, r1.recall_at_1.delta);  // the observed change stays
  EXPECT_NE(std::make_pair(r3.recall_at_1.lower, r3.recall_at_1.upper),
            std::make_pair(r1.recall_at_1.lower, r1.recall_at_1.upper));
  // A wider confidence gives a wider interval from the same resamples.
  PairedBootstrapOptions wide = one;
  wide.confidence = 0.99;
  const PairedComparison r4 = ComparePaired(a, b, wide);
  EXPECT_LE(r4.recall_at_1.lower, r1.recall_at_1.lower);
  EXPECT_GE(r4.recall_at_1.upper, r1.recall_at_1.upper);
}

TEST(PairedComparison, OneResampleIsItsOwnInterval) {
  PairedBootstrapOptions o;
  o.resamples = 1;
  const PairedComparison r = ComparePaired(HandA(), HandB(), o);
  EXPECT_EQ(r.recall_at_1.lower, r.recall_at_1.upper);
  EXPECT_EQ(r.max_f1.lower, r.max_f1.upper);
}

TEST(OutcomeMetrics, EqualEvaluateOnTheSameMatches) {
  std::mt19937_64 rng(3);
  const int64_t refs = 12, queries = 40;
  std::vector<std::vector<int64_t>> true_refs(queries);
  std::vector<QueryMatch> matches;
  for (int64_t q = 0; q < queries; ++q) {
    if (q % 7 != 3) true_refs[q] = {q % refs, (q + 1) % refs};  // some queries without a match
    QueryMatch m;
    m.query = q;
    m.best = static_cast<int64_t>(rng() % refs);
    m.top = {m.best, (m.best + 1) % refs, (m.best + 2) % refs, (m.best + 3) % refs,
             (m.best + 4) % refs};
    m.quality = static_cast<double>(rng() % 10) / 10;  // ties
    matches.push_back(m);
  }
  for (auto& t : true_refs) std::sort(t.begin(), t.end());
  const GroundTruth truth(refs, true_refs);
  // Recall@N needs k >= N: evaluate R@1 and the paper curve directly.
  const PrCurve paper = PaperPrCurve(matches, truth);
  const double recall_at_1 = RecallAtNs(matches, truth, {1}).front().recall;
  const QueryOutcomes o = QueryOutcomesOf(matches, truth);
  const OutcomeMetrics m = OutcomeMetricsOf(o);
  EXPECT_EQ(m.recall_at_1, recall_at_1);
  EXPECT_EQ(m.max_f1, paper.max_f1);
  int64_t correct = 0;
  for (char c : o.correct) correct += c;
  EXPECT_EQ(m.f1_floor, F1FromRecallAt1(static_cast<double>(correct) / queries));
  EXPECT_TRUE(m.max_f1_at_floor);  // the paper's max F1 is always its floor (docs/metrics.md)
  const nlohmann::json j = QueryOutcomesToJson(o);
  EXPECT_EQ(j["query"].size(), 40u);
  EXPECT_EQ(j["has_match"][3], false);
}

// A resample is the queries repeated by their weights: the weighted sweep must be PaperPrCurve of
// those repeated matches, and the closed form the resamples use must give the same max F1.
TEST(PaperSweep, WeightedSweepAndClosedFormEqualPaperPrCurveOnTheRepeatedQueries) {
  std::mt19937_64 rng(11);
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = 1 + static_cast<int64_t>(rng() % 12);
    QueryOutcomes o;
    std::vector<int32_t> weights(n, 0);
    for (int64_t k = 0; k < n; ++k) ++weights[rng() % n];
    std::vector<QueryMatch> repeated;
    std::vector<std::vector<int64_t>> truth;
    int64_t tp = 0;
    for (int64_t q = 0; q < n; ++q) {
      o.queries.push_back(q);
      // Few qualities (ties) and, in some trials, no correct query at all.
      o.quality.push_back(static_cast<double>(rng() % 3) / 4);
      o.correct.push_back(trial % 4 != 0 && rng() % 2 == 0);
      o.has_match.push_back(1);
      tp += o.correct.back() ? weights[q] : 0;
      for (int32_t w = 0; w < weights[q]; ++w) {
        QueryMatch m;
        m.query = static_cast<int64_t>(repeated.size());
        m.best = o.correct.back() ? 0 : 1;
        m.quality = o.quality.back();
        repeated.push_back(m);
        truth.push_back({0});
      }
    }
    const double expected = PaperPrCurve(repeated, GroundTruth(2, truth)).max_f1;
    const internal::PaperSweep sweep(o);
    const double exact = sweep.MaxF1(weights, n), closed = sweep.ClosedFormMaxF1(weights, n, tp);
    ASSERT_EQ(std::isnan(exact), std::isnan(expected)) << trial;
    ASSERT_EQ(std::isnan(closed), std::isnan(expected)) << trial;
    if (std::isnan(expected)) continue;
    EXPECT_EQ(exact, expected) << trial;
    EXPECT_NEAR(closed, expected, 1e-15) << trial;
  }
}

TEST(OutcomeMetrics, FloorFlag) {
  EXPECT_TRUE(MaxF1AtFloor(0.5, 0.5));
  EXPECT_TRUE(MaxF1AtFloor(0.5 + 1e-15, 0.5));
  EXPECT_FALSE(MaxF1AtFloor(0.51, 0.5));
  EXPECT_FALSE(MaxF1AtFloor(NAN, 0.5));
  // One wrong query: the only point is 0/0 recall, so max F1 is undefined (not at the floor 0).
  const OutcomeMetrics m = OutcomeMetricsOf(Outcomes({0}));
  EXPECT_TRUE(std::isnan(m.max_f1));
  EXPECT_EQ(m.f1_floor, 0);
  EXPECT_FALSE(m.max_f1_at_floor);
}

TEST(PairedComparison, CommonQueriesPairsById) {
  QueryOutcomes a = HandA(), b = HandB();
  b.queries = {2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
  const auto [ca, cb] = CommonQueries(a, b);
  EXPECT_EQ(ca.queries, (std::vector<int64_t>{2, 3, 4, 5, 6, 7, 8, 9}));
  EXPECT_EQ(cb.queries, ca.queries);
  EXPECT_EQ(cb.correct, (std::vector<char>{0, 1, 1, 1, 1, 1, 1, 1}));  // B's entries 0..7
  EXPECT_THAT([&] { ComparePaired(a, b); },
              ::testing::ThrowsMessage<Error>(HasSubstr("the same queries")));
  EXPECT_NO_THROW(ComparePaired(ca, cb));
}

TEST(PairedComparison, ErrorsNameTheField) {
  PairedBootstrapOptions o;
  o.resamples = 0;
  EXPECT_THAT([&] { ComparePaired(HandA(), HandB(), o); },
              ::testing::ThrowsMessage<Error>(
                  HasSubstr("PairedBootstrapOptions::resamples must be >= 1, got 0")));
  o = {};
  o.confidence = 1;
  EXPECT_THAT([&] { o.Check(); },
              ::testing::ThrowsMessage<Error>(HasSubstr("PairedBootstrapOptions::confidence")));
  o = {};
  o.num_threads = -1;
  EXPECT_THAT([&] { o.Check(); },
              ::testing::ThrowsMessage<Error>(HasSubstr("PairedBootstrapOptions::num_threads")));
  QueryOutcomes bad = HandA();
  bad.quality.pop_back();
  EXPECT_THAT([&] { ComparePaired(bad, bad); },
              ::testing::ThrowsMessage<Error>(HasSubstr("10 queries but")));
  bad = HandA();
  bad.has_match[0] = 0;
  EXPECT_THAT([&] { bad.Check(); },
              ::testing::ThrowsMessage<Error>(HasSubstr("correct but has no true match")));
  EXPECT_THROW(ComparePaired(QueryOutcomes{}, QueryOutcomes{}), Error);
}

TEST(PairedComparison, JsonHasEveryFigure) {
  const nlohmann::json j = PairedComparisonToJson(ComparePaired(HandA(), HandB()));
  EXPECT_EQ(j["queries"], 10);
  EXPECT_EQ(j["mcnemar"]["b"], 1);
  EXPECT_EQ(j["mcnemar"]["c"], 8);
  EXPECT_DOUBLE_EQ(j["mcnemar"]["p_value"].get<double>(), 20.0 / 512);
  for (const char* key : {"delta", "lower", "upper", "undefined_resamples"}) {
    EXPECT_TRUE(j["delta_recall_at_1"].contains(key)) << key;
    EXPECT_TRUE(j["delta_max_f1_paper"].contains(key)) << key;
  }
  EXPECT_EQ(j["a"]["max_f1_at_floor"], true);
  EXPECT_EQ(j["bootstrap"]["resamples"], 10000);
  EXPECT_EQ(j["bootstrap"]["seed"], 1);
}

}  // namespace
}  // namespace vprfilter
