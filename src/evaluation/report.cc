#include "vprfilter/evaluation/report.h"

#include <cmath>
#include <filesystem>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "evaluation/report_parts.h"
#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

std::string EncodePng(const cv::Mat& image, const std::string& name) {
  std::vector<uchar> bytes;
  if (!cv::imencode(".png", image, bytes)) throw Error("report: cannot encode " + name + " as PNG");
  return {bytes.begin(), bytes.end()};
}

}  // namespace

Tensor ArgmaxHeatmap(const Tensor& layer_output) {
  const Shape& s = layer_output.shape();
  const bool batched = s.size() == 4 && s[0] == 1;
  if (!(s.size() == 3 || batched) || layer_output.empty()) {
    throw Error(
        "ArgmaxHeatmap: expected a non-empty C x H x W (or 1 x C x H x W) layer output, not " +
        ShapeToString(s));
  }
  const int64_t channels = s[s.size() - 3], plane = s[s.size() - 2] * s[s.size() - 1];
  std::vector<float> peak(channels);
  std::vector<int64_t> where(channels);
  double mean = 0;
  for (int64_t c = 0; c < channels; ++c) {
    const float* map = layer_output.data() + c * plane;
    int64_t best = 0;
    for (int64_t k = 0; k < plane; ++k) {
      if (!std::isfinite(map[k])) {
        throw Error(fmt::format("ArgmaxHeatmap: non-finite activation in map {} at {}", c, k));
      }
      if (map[k] > map[best]) best = k;  // strict: ties keep the first position
    }
    peak[c] = map[best];
    where[c] = best;
    mean += map[best];
  }
  mean /= static_cast<double>(channels);
  Tensor heatmap({s[s.size() - 2], s[s.size() - 1]});
  for (int64_t c = 0; c < channels; ++c) {
    if (peak[c] > mean) heatmap.data()[where[c]] += 1;
  }
  return heatmap;
}

void WriteReport(const std::string& dir, const ReportInputs& inputs) {
  if (inputs.metrics == nullptr) throw Error("report " + dir + ": the metrics are missing");
  if (inputs.heatmap_before.has_value() != inputs.heatmap_after.has_value()) {
    throw Error("report " + dir + ": the filter heat map needs both the before and after maps");
  }
  std::filesystem::create_directories(dir);
  const std::string title = inputs.title.empty() ? "vprfilter evaluation" : inputs.title;
  // Drawn and encoded before anything is written, so that a bad input leaves no partial report.
  std::vector<report::Picture> pictures;
  auto add = [&](std::string file, std::string caption, const cv::Mat& image) {
    std::string png = EncodePng(image, file);
    pictures.push_back({std::move(file), std::move(caption), std::move(png)});
  };
  add("pr_paper.png",
      "paper precision-recall: exact sweep over every quality value and the authors' fixed "
      "thresholds",
      report::DrawPaperPr(title, *inputs.metrics));
  add("pr_standard.png", "standard precision-recall of the best match, with AUPRC",
      report::DrawStandardPr(title, *inputs.metrics));
  if (inputs.distances != nullptr) {
    add("distances.png",
        "queries (rows) x references (columns), bright = similar; white outline: ground truth; "
        "dots: best matches (green correct, red wrong)",
        report::DrawDistances(title, *inputs.distances, inputs.matches, inputs.truth));
  }
  if (inputs.matches != nullptr && !inputs.matches->empty() && !inputs.query_images.empty()) {
    add("matches.png",
        "queries (left) beside their best match (right); border green: correct, red: wrong, grey: "
        "no ground truth",
        report::DrawMatches(*inputs.matches, inputs.truth, inputs.query_images,
                            inputs.reference_images));
  }
  if (inputs.heatmap_before.has_value()) {
    add("filter_heatmap.png",
        "extraction-layer arg-max positions of the maps whose peak exceeds the mean peak, before "
        "and after filtering (method.md §9)",
        report::DrawHeatmaps(*inputs.heatmap_before, *inputs.heatmap_after));
  }
  const nlohmann::json summary =
      inputs.summary.is_null() ? MetricsToJson(*inputs.metrics) : inputs.summary;
  const std::string html = report::ReportHtml(title, summary, pictures);
  const std::filesystem::path root(dir);
  for (const report::Picture& p : pictures) WriteFileAtomically((root / p.file).string(), p.png);
  WriteFileAtomically((root / "report.html").string(), html);
}

}  // namespace vprfilter
