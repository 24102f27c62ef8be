#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/tensor.h"
#include "vprfilter/evaluation/ground_truth.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/evaluation/place_matching.h"

namespace vprfilter {

// What a report shows (method.md §7, 9): everything is optional but the metrics.
struct ReportInputs {
  std::string title;
  nlohmann::json summary;  // the summary.json object (metrics and protocol)
  const EvaluationReport* metrics = nullptr;
  const Tensor* distances = nullptr;  // queries x references
  const std::vector<QueryMatch>* matches = nullptr;
  const GroundTruth* truth = nullptr;
  std::vector<std::string> query_images;  // per evaluated query (same order as matches)
  std::vector<std::string> reference_images;
  // method.md §9 filter visualisation, 13x13-style heat maps of the extraction layer's arg-max
  // positions (maps whose peak exceeds the mean peak) before and after filtering, one image each.
  std::optional<Tensor> heatmap_before, heatmap_after;  // H x W counts
};

// method.md §9: for one image's extraction-layer output (C x H x W), the H x W counts of the
// arg-max positions of the maps whose peak exceeds the mean peak over all maps (ties: first
// position).
Tensor ArgmaxHeatmap(const Tensor& layer_output);

// Writes into `dir`: pr_paper.png, pr_standard.png, distances.png, matches.png (query beside its
// best match, green border if correct, red if not), filter_heatmap.png when given, and one
// self-contained report.html (images inlined as base64) with the metrics table. Atomic writes.
void WriteReport(const std::string& dir, const ReportInputs& inputs);

}  // namespace vprfilter
