#include "experiment_charts.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>

#include <opencv2/imgproc.hpp>

#include "core/plot_canvas.h"
#include "experiment_outputs.h"

namespace vprfilter {
namespace {

using nlohmann::json;

constexpr int kBar = 34, kGap = 10, kGroupGap = 36, kLeft = 80, kTop = 60, kHeight = 360;

double MaxF1(const ExperimentRow& row) {
  const json& v = row.metrics.value("max_f1_paper", json());
  return v.is_number() ? v.get<double>() : std::nan("");
}

// In a chart of one extraction layer or one sweep the layer names that every bar shares are left
// out of the labels; the overview chart labels bars as the tables do.
Bar RowBar(const ExperimentRow& r, int64_t max_sets, bool short_label) {
  std::string label = ConfigurationName(r);
  if (short_label && r.kind == ExperimentRowKind::kSameLayer)
    label = "same layer" + MatchingSuffix(r);
  // A sweep group holds one matching (single frame or one sequence twin), named in its label.
  if (short_label && r.kind == ExperimentRowKind::kCalibrationCount)
    label = SetCount(r.calibration_sets);
  return {label, MaxF1(r), RowColour(r, max_sets)};
}

// Groups in the order their key (by default the extraction layer) first appears in `rows`.
std::vector<BarGroup> ByExtractionLayer(
    const std::vector<ExperimentRow>& rows, const std::vector<ExperimentRowKind>& kinds,
    int64_t max_sets, bool short_labels,
    const std::function<std::string(const ExperimentRow&)>& key = {}) {
  std::vector<BarGroup> groups;
  for (const ExperimentRow& r : rows) {
    if (std::find(kinds.begin(), kinds.end(), r.kind) == kinds.end()) continue;
    const std::string label = key ? key(r) : r.extraction_layer;
    auto group = std::find_if(groups.begin(), groups.end(),
                              [&](const BarGroup& g) { return g.label == label; });
    if (group == groups.end()) {
      groups.push_back({label, {}});
      group = groups.end() - 1;
    }
    group->bars.push_back(RowBar(r, max_sets, short_labels));
  }
  return groups;
}

}  // namespace

cv::Scalar RowColour(const ExperimentRow& row, int64_t max_sets) {
  if (row.kind == ExperimentRowKind::kNone) return plot::kGrey;
  if (row.kind == ExperimentRowKind::kBaseline) return cv::Scalar(150, 60, 130);  // purple (BGR)
  if (row.kind == ExperimentRowKind::kSameLayer) return plot::kGreen;
  if (row.kind == ExperimentRowKind::kRandom || row.kind == ExperimentRowKind::kSoftRandom) {
    return plot::kOrange;
  }
  if (row.kind == ExperimentRowKind::kSoft) return cv::Scalar(60, 160, 220);     // amber (BGR)
  if (row.kind == ExperimentRowKind::kSoftHard) return cv::Scalar(40, 90, 200);  // brown (BGR)
  if (row.kind == ExperimentRowKind::kCalibrationCount && max_sets > 1) {
    // Blend from a light blue (1 set) to the early filters' blue (all sets).
    const double t = static_cast<double>(row.calibration_sets - 1) / (max_sets - 1);
    const cv::Scalar light(235, 205, 160);
    return light + (plot::kBlue - light) * std::clamp(t, 0.0, 1.0);
  }
  return plot::kBlue;
}

void WriteBarChart(const BarChart& chart, const std::string& png) {
  plot::CheckPngPath(png);
  int label_length = 0, plot_width = kGap;
  for (const BarGroup& g : chart.groups) {
    for (const Bar& b : g.bars) {
      label_length = std::max(label_length, plot::TextSize(b.label).width);
      plot_width += kBar + kGap;
    }
    plot_width += kGroupGap - kGap;
  }
  label_length = std::min(label_length, 420);
  const int bottom = kTop + kHeight, group_row = bottom + label_length + 40;
  const int width =
      std::max({320, kLeft + plot_width, kLeft + plot::TextSize(chart.title).width}) + 20;
  cv::Mat image(group_row + 30, width, CV_8UC3, plot::kWhite);
  const int right = width - 20;
  auto y_of = [&](double v) { return bottom - static_cast<int>(v * kHeight + 0.5); };
  for (int t = 0; t <= 5; ++t) {  // y axis: 0, 0.2, ..., 1 with grid lines
    const int y = y_of(t / 5.0);
    cv::line(image, {kLeft, y}, {right, y}, plot::kGrid, 1);
    plot::Text(image, fmt::format("{:.1f}", t / 5.0), {kLeft - 40, y + 6});
  }
  cv::rectangle(image, cv::Point(kLeft, kTop), cv::Point(right, bottom), plot::kBlack, 1);
  plot::VerticalText(image, chart.value_label, 12, kTop + kHeight / 2);
  plot::Text(image, chart.title, {kLeft, 30});
  int x = kLeft + kGap;
  for (const BarGroup& g : chart.groups) {
    const int group_left = x;
    for (const Bar& b : g.bars) {
      if (std::isfinite(b.value)) {
        const double v = std::clamp(b.value, 0.0, 1.0);
        cv::rectangle(image, cv::Point(x, y_of(v)), cv::Point(x + kBar, bottom), b.colour,
                      cv::FILLED);
        plot::Text(image, fmt::format("{:.3f}", b.value), {x - 4, y_of(v) - 6}, 0.45);
      } else {
        plot::Text(image, "n/a", {x + 4, bottom - 6}, 0.45);
      }
      // The label reads bottom to top below the axis (VerticalText centres it on y).
      const int length = std::min(plot::TextSize(b.label).width, label_length);
      plot::VerticalText(image, b.label, x + kBar / 2 - 8, bottom + 12 + length / 2);
      x += kBar + kGap;
    }
    const int group_right = x - kGap;
    cv::line(image, {group_left, group_row - 18}, {group_right, group_row - 18}, plot::kBlack, 1);
    plot::CentredText(image, g.label, (group_left + group_right) / 2, group_row,
                      std::max(group_right - group_left, 60), plot::kTextScale);
    x += kGroupGap - kGap;
  }
  plot::WritePng(image, png);
}

std::vector<BarGroup> CalibrationCountGroups(const std::vector<ExperimentRow>& rows,
                                             int64_t max_sets) {
  const auto sweep_key = [](const ExperimentRow& r) {
    return fmt::format("{} (filter {}){}", r.extraction_layer, r.filter_layer, MatchingSuffix(r));
  };
  std::vector<BarGroup> sweep =
      ByExtractionLayer(rows, {ExperimentRowKind::kCalibrationCount}, max_sets, true, sweep_key);
  for (BarGroup& g : sweep) {
    // Exists: the group was made from such rows.
    const auto filter = std::find_if(rows.begin(), rows.end(), [&](const ExperimentRow& r) {
      return r.kind == ExperimentRowKind::kCalibrationCount && sweep_key(r) == g.label;
    });
    const auto baseline = std::find_if(rows.begin(), rows.end(), [&](const ExperimentRow& r) {
      return r.kind == ExperimentRowKind::kNone && r.extraction_layer == filter->extraction_layer &&
             MatchingSuffix(r) == MatchingSuffix(*filter);
    });
    if (baseline != rows.end()) {
      Bar bar = RowBar(*baseline, max_sets, true);
      bar.label = "no filter";  // the group label names the matching
      g.bars.insert(g.bars.begin(), bar);
    }
  }
  return sweep;
}

std::vector<std::string> WriteExperimentCharts(const std::vector<ExperimentRow>& rows,
                                               const std::string& out_dir) {
  const std::filesystem::path dir(out_dir);
  const std::string axis = "max F1 (paper)";
  int64_t max_sets = 1;
  for (const ExperimentRow& r : rows) {
    if (r.kind == ExperimentRowKind::kCalibrationCount)
      max_sets = std::max(max_sets, r.calibration_sets);
  }
  std::vector<std::string> written;
  auto write = [&](const BarChart& chart, const std::string& name) {
    if (chart.groups.empty()) return;
    WriteBarChart(chart, (dir / name).string());
    written.push_back(name);
  };

  std::vector<BarGroup> overview = ByExtractionLayer(
      rows,
      {ExperimentRowKind::kNone, ExperimentRowKind::kSameLayer, ExperimentRowKind::kEarly,
       ExperimentRowKind::kRandom, ExperimentRowKind::kCalibrationCount, ExperimentRowKind::kSoft,
       ExperimentRowKind::kSoftRandom, ExperimentRowKind::kSoftHard},
      max_sets, false);
  // The comparison rows as one group of their own, labelled by their names.
  BarGroup baselines{"baselines", {}};
  for (const ExperimentRow& r : rows) {
    if (r.kind == ExperimentRowKind::kBaseline)
      baselines.bars.push_back(RowBar(r, max_sets, false));
  }
  if (!baselines.bars.empty()) overview.push_back(std::move(baselines));
  write({"max F1 (paper) of every configuration", axis, overview}, "max_f1.png");
  for (const BarGroup& g : ByExtractionLayer(
           rows,
           {ExperimentRowKind::kNone, ExperimentRowKind::kSameLayer, ExperimentRowKind::kEarly,
            ExperimentRowKind::kRandom, ExperimentRowKind::kSoft, ExperimentRowKind::kSoftRandom,
            ExperimentRowKind::kSoftHard},
           max_sets, true)) {
    write({fmt::format("max F1 (paper), descriptors from {}", g.label), axis, {g}},
          fmt::format("max_f1_{}.png", FileSafe(g.label)));
  }
  write({"max F1 (paper) against calibration sets", axis, CalibrationCountGroups(rows, max_sets)},
        "calibration_count.png");
  return written;
}

}  // namespace vprfilter
