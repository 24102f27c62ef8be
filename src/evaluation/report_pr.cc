// The PR pictures of a report (method.md §7): the paper's curve with the authors' fixed thresholds,
// and the standard curve with its AUPRC.

#include <cmath>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "core/plot_canvas.h"
#include "evaluation/report_parts.h"

namespace vprfilter::report {
namespace {

using namespace plot;  // NOLINT: the shared drawing helpers of core/plot_canvas.h

std::string Number(double v) { return std::isfinite(v) ? fmt::format("{:.4f}", v) : "n/a"; }

// Undefined points (0/0) stay in the metrics' curves but cannot be drawn.
std::vector<cv::Point> CurvePoints(const Axes& axes, const std::vector<PrPoint>& points) {
  std::vector<cv::Point> out;
  for (const PrPoint& p : points) {
    if (std::isfinite(p.precision) && std::isfinite(p.recall)) {
      out.push_back(axes.At(p.recall, p.precision));
    }
  }
  return out;
}

// The point reaching max F1 (first in curve order), ringed so it can be found on the curve.
void MarkMaxF1(cv::Mat& image, const Axes& axes, const PrCurve& curve, const cv::Scalar& colour) {
  for (const PrPoint& p : curve.points) {
    if (p.threshold == curve.max_f1_threshold && std::isfinite(p.precision) &&
        std::isfinite(p.recall)) {
      cv::circle(image, axes.At(p.recall, p.precision), 8, colour, 2, cv::LINE_AA);
      return;
    }
  }
}

struct Canvas {
  cv::Mat image{600, 1000, CV_8UC3, kWhite};
  Axes axes{cv::Rect(90, 60, 560, 450), -0.02, 1.02, -0.02, 1.02};
};

Canvas PrCanvas(const std::string& title) {
  Canvas c;
  c.axes.Draw(c.image, "recall", "precision");
  CentredText(c.image, title, 500, 30, 960, 0.6);
  return c;
}

}  // namespace

cv::Mat DrawPaperPr(const std::string& title, const EvaluationReport& metrics) {
  Canvas c = PrCanvas(title + ": paper PR (accept when quality <= t)");
  Polyline(c.image, CurvePoints(c.axes, metrics.paper.points), kBlue, 0);
  for (const cv::Point& p : CurvePoints(c.axes, metrics.paper_fixed.points)) {
    cv::circle(c.image, p, 4, kOrange, cv::FILLED, cv::LINE_AA);
  }
  MarkMaxF1(c.image, c.axes, metrics.paper, kBlue);
  const int lx = 680;
  LegendEntry(c.image, {lx, 80}, kBlue, "exact sweep (every quality)");
  cv::circle(c.image, {lx + 15, 105}, 4, kOrange, cv::FILLED, cv::LINE_AA);
  Text(c.image, "authors' fixed thresholds", {lx + 38, 110});
  Text(c.image, "max F1 (exact): " + Number(metrics.paper.max_f1), {lx, 150});
  Text(c.image, "  at t = " + Number(metrics.paper.max_f1_threshold), {lx, 172});
  Text(c.image, "max F1 (fixed): " + Number(metrics.paper_fixed.max_f1), {lx, 196});
  Text(c.image, "F1 floor 2a/(1+a): " + Number(metrics.f1_floor), {lx, 220});
  Text(c.image,
       fmt::format("queries: {}, without match: {}", metrics.num_queries,
                   metrics.queries_without_match.size()),
       {lx, 250});
  return c.image;
}

cv::Mat DrawStandardPr(const std::string& title, const EvaluationReport& metrics) {
  Canvas c = PrCanvas(title + ": standard PR (score = 1 - distance of the best match)");
  // The AUPRC's trapezoid starts at (recall 0, precision 1); the line does too.
  std::vector<cv::Point> points{c.axes.At(0, 1)};
  for (const cv::Point& p : CurvePoints(c.axes, metrics.standard.curve.points)) points.push_back(p);
  Polyline(c.image, points, kRed, 0);
  MarkMaxF1(c.image, c.axes, metrics.standard.curve, kRed);
  const int lx = 680;
  LegendEntry(c.image, {lx, 80}, kRed, "standard PR, AUPRC " + Number(metrics.standard.auprc));
  Text(c.image, "R@100P: " + Number(metrics.standard.recall_at_100_precision), {lx, 120});
  Text(c.image, "max F1: " + Number(metrics.standard.curve.max_f1), {lx, 144});
  Text(c.image, fmt::format("recall over {} queries with a match", metrics.queries_with_match),
       {lx, 174}, 0.45);
  return c.image;
}

}  // namespace vprfilter::report
