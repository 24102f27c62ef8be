// Precision-recall curves of method.md section 7: the paper's (quality threshold) and the standard
// one (similarity threshold).
#include <algorithm>
#include <cmath>
#include <numeric>

#include "evaluation/match_correctness.h"
#include "vprfilter/core/error.h"
#include "vprfilter/evaluation/metrics.h"

namespace vprfilter {
namespace {

constexpr double kNaN = NAN;

double Ratio(int64_t num, int64_t den) {
  return den == 0 ? kNaN : static_cast<double>(num) / static_cast<double>(den);
}

}  // namespace

namespace internal {

std::vector<char> CorrectBestMatches(const std::vector<QueryMatch>& matches,
                                     const GroundTruth& truth) {
  if (static_cast<int64_t>(matches.size()) != truth.num_queries()) {
    throw Error("evaluation: " + std::to_string(matches.size()) +
                " matched queries but the ground truth is " + truth.ShapeString());
  }
  std::vector<char> correct(matches.size());
  for (size_t i = 0; i < matches.size(); ++i) {
    const QueryMatch& m = matches[i];
    if (m.query != static_cast<int64_t>(i)) {
      throw Error("evaluation: match " + std::to_string(i) + " is for query " +
                  std::to_string(m.query) + ", expected the matches in query order");
    }
    if (m.best < 0 || m.best >= truth.num_references()) {
      throw Error("evaluation: query " + std::to_string(i) + " matched reference " +
                  std::to_string(m.best) + " but the ground truth is " + truth.ShapeString());
    }
    correct[i] = truth.IsMatch(m.best, m.query);
  }
  return correct;
}

double F1(double precision, double recall) {
  if (std::isnan(precision) || std::isnan(recall)) return kNaN;
  if (precision + recall == 0) return 0;
  return 2 * precision * recall / (precision + recall);
}

void SetMaxF1(PrCurve& curve) {
  curve.max_f1 = kNaN;
  curve.max_f1_threshold = kNaN;
  for (const PrPoint& p : curve.points) {
    const double f1 = F1(p.precision, p.recall);
    if (!std::isnan(f1) && (std::isnan(curve.max_f1) || f1 > curve.max_f1)) {
      curve.max_f1 = f1;
      curve.max_f1_threshold = p.threshold;
    }
  }
}

}  // namespace internal

const std::vector<double>& AuthorsQualityThresholds() {
  static const std::vector<double> thresholds = {
      0.0001, 0.0005, 0.001, 0.0015, 0.002, 0.0025, 0.003, 0.0035, 0.004, 0.0045, 0.005,
      0.0055, 0.0065, 0.007, 0.0075, 0.008, 0.0085, 0.009, 0.0095, 0.01,  0.011,  0.012,
      0.013,  0.014,  0.015, 0.0175, 0.02,  0.025,  0.03,  0.035,  0.04,  0.045,  0.05,
      0.06,   0.07,   0.08,  0.09,   0.1,   0.12,   0.14,  0.16,   0.18,  0.2,    0.22,
      0.24,   0.26,   0.28,  0.3,    0.32,  0.34,   0.36,  0.38,   0.4,   0.42,   0.44,
      0.46,   0.48,   0.5,   0.6,    0.7,   0.8,    0.9,   1.0};
  return thresholds;
}

PrCurve PaperPrCurve(const std::vector<QueryMatch>& matches, const GroundTruth& truth,
                     const std::vector<double>& thresholds) {
  const std::vector<char> correct = internal::CorrectBestMatches(matches, truth);
  const auto n = static_cast<int64_t>(matches.size());
  std::vector<int64_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](int64_t a, int64_t b) { return matches[a].quality < matches[b].quality; });
  std::vector<double> sorted_quality(n);
  std::vector<int64_t> tp_prefix(n + 1, 0);  // true positives among the i lowest qualities
  for (int64_t i = 0; i < n; ++i) {
    sorted_quality[i] = matches[order[i]].quality;
    tp_prefix[i + 1] = tp_prefix[i] + correct[order[i]];
  }
  PrCurve curve;
  for (const double t : thresholds) {
    // Accepted = quality <= t, so equal qualities are accepted together.
    const int64_t accepted =
        std::upper_bound(sorted_quality.begin(), sorted_quality.end(), t) - sorted_quality.begin();
    PrPoint p;
    p.threshold = t;
    p.tp = tp_prefix[accepted];
    p.fp = accepted - p.tp;
    p.fn = n - accepted;
    p.precision = Ratio(p.tp, p.tp + p.fp);
    p.recall = Ratio(p.tp, p.tp + p.fn);
    curve.points.push_back(p);
  }
  internal::SetMaxF1(curve);
  return curve;
}

PrCurve PaperPrCurve(const std::vector<QueryMatch>& matches, const GroundTruth& truth) {
  std::vector<double> qualities;
  qualities.reserve(matches.size());
  for (const QueryMatch& m : matches) qualities.push_back(m.quality);
  std::sort(qualities.begin(), qualities.end());
  qualities.erase(std::unique(qualities.begin(), qualities.end()), qualities.end());
  return PaperPrCurve(matches, truth, qualities);
}

StandardPr StandardPrCurve(const std::vector<QueryMatch>& matches, const GroundTruth& truth) {
  const std::vector<char> correct = internal::CorrectBestMatches(matches, truth);
  const auto n = static_cast<int64_t>(matches.size());
  int64_t with_match = 0;
  for (int64_t q = 0; q < n; ++q) with_match += truth.HasMatch(q);
  auto score = [&](int64_t q) { return 1.0 - static_cast<double>(matches[q].distance); };
  std::vector<int64_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int64_t a, int64_t b) { return score(a) > score(b); });

  StandardPr result;
  int64_t tp = 0, fp = 0;
  for (int64_t i = 0; i < n;) {
    // Accept every query with score >= t: the whole group of equal scores at once.
    const double t = score(order[i]);
    for (; i < n && score(order[i]) == t; ++i) (correct[order[i]] ? tp : fp) += 1;
    PrPoint p;
    p.threshold = t;
    p.tp = tp;
    p.fp = fp;
    p.fn = with_match - tp;  // true-match queries not (correctly) retrieved
    p.precision = Ratio(tp, tp + fp);
    p.recall = Ratio(tp, with_match);
    result.curve.points.push_back(p);
  }
  internal::SetMaxF1(result.curve);

  if (with_match == 0) {
    result.auprc = kNaN;
    result.recall_at_100_precision = kNaN;
    return result;
  }
  double prev_recall = 0, prev_precision = 1;
  result.auprc = 0;
  result.recall_at_100_precision = 0;
  for (const PrPoint& p : result.curve.points) {
    result.auprc += (p.recall - prev_recall) * (p.precision + prev_precision) / 2;
    prev_recall = p.recall;
    prev_precision = p.precision;
    if (p.precision == 1) {
      result.recall_at_100_precision = std::max(result.recall_at_100_precision, p.recall);
    }
  }
  return result;
}

}  // namespace vprfilter
