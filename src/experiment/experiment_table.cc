// The results table of results.md and the console (docs/experiment.md, "Outputs").
#include <fmt/format.h>

#include <cmath>

#include "experiment_outputs.h"
#include "row_comparisons.h"
#include "vprfilter/experiment/experiment.h"

namespace vprfilter {
namespace {

using nlohmann::json;

std::string Signed(double v) { return std::isnan(v) ? "n/a" : fmt::format("{:+.4f}", v); }

std::string DeltaCell(const std::optional<PairedComparison>& c, bool max_f1) {
  if (!c) return "-";
  const BootstrapInterval& i = max_f1 ? c->max_f1 : c->recall_at_1;
  return fmt::format("{} [{}, {}]", Signed(i.delta), Signed(i.lower), Signed(i.upper));
}

// Three significant digits; small values in scientific notation rather than as 0.000.
std::string PValue(const std::optional<PairedComparison>& c) {
  if (!c) return "-";
  const double p = c->mcnemar.p_value;
  return p >= 0.001 ? fmt::format("{:.3f}", p) : fmt::format("{:.1e}", p);
}

}  // namespace

namespace internal {

std::string MetricCell(const json& value) {
  return value.is_number() ? fmt::format("{:.4f}", value.get<double>()) : "n/a";
}

const std::vector<std::pair<std::string, std::string>>& MetricColumns() {
  static const std::vector<std::pair<std::string, std::string>> columns = {
      {"max_f1_paper", "max F1 (paper)"},
      {"f1_floor", "F1 floor"},
      {"f1_from_recall_at_1", "F1 from R@1"},
      {"recall_at_1", "R@1"},
      {"recall_at_5", "R@5"},
      {"auprc", "AUPRC"},
      {"max_f1_standard", "max F1 (standard)"}};
  return columns;
}

bool MaxF1AtFloor(const ExperimentRow& row) {
  const json& f1 = row.metrics.value("max_f1_paper", json());
  const json& floor = row.metrics.value("f1_floor", json());
  return f1.is_number() && floor.is_number() &&
         vprfilter::MaxF1AtFloor(f1.get<double>(), floor.get<double>());
}

}  // namespace internal

ExperimentTable MakeExperimentTable(const ExperimentConfig& config,
                                    const std::vector<ExperimentRow>& rows) {
  const PairedBootstrapOptions& bootstrap = config.comparison;
  const std::string interval = fmt::format("{:g}%", 100 * bootstrap.confidence);
  ExperimentTable table;
  table.headers = {"extraction layer", "configuration", "maps removed"};
  for (const auto& [key, header] : internal::MetricColumns()) table.headers.push_back(header);
  for (const char* what : {"delta R@1", "delta max F1 (paper)"}) {
    table.headers.push_back(fmt::format("{} [{} CI]", what, interval));
  }
  table.headers.push_back("p vs no filter");
  table.headers.push_back("p vs random");
  const auto& metrics = internal::MetricColumns();
  const size_t max_f1_column =
      3 + (std::find_if(metrics.begin(), metrics.end(),
                        [](const auto& column) { return column.first == "max_f1_paper"; }) -
           metrics.begin());
  bool any_floor = false, any_comparison = false, any_baseline = false;
  for (const ExperimentRow& r : rows) {
    std::vector<std::string> cells = {r.extraction_layer.empty() ? "-" : r.extraction_layer,
                                      ConfigurationName(r), std::to_string(r.maps_removed)};
    for (const auto& [key, header] : internal::MetricColumns()) {
      cells.push_back(internal::MetricCell(r.metrics.value(key, json())));
    }
    if (internal::MaxF1AtFloor(r)) {
      cells[max_f1_column] += " (= floor)";
      any_floor = true;
    }
    cells.push_back(DeltaCell(r.vs_no_filter, false));
    cells.push_back(DeltaCell(r.vs_no_filter, true));
    cells.push_back(PValue(r.vs_no_filter));
    cells.push_back(PValue(r.vs_random_control));
    any_comparison = any_comparison || r.vs_no_filter;
    any_baseline = any_baseline || r.kind == ExperimentRowKind::kBaseline;
    table.cells.push_back(std::move(cells));
  }
  if (any_comparison) {
    const std::string baselines = !any_baseline
                                      ? ""
                                      : fmt::format(" (a baseline: the no-filter row of {})",
                                                    internal::BaselineComparisonLayer(config));
    table.notes.push_back(fmt::format(
        "delta: the row minus the no-filter row of its extraction layer and matching{}, on the "
        "test queries both evaluate; [lower, upper]: the {} percentile interval of a paired "
        "bootstrap over those queries ({} resamples, seed {}; docs/metrics.md).",
        baselines, interval, bootstrap.resamples, bootstrap.seed));
    table.notes.push_back(
        "p vs no filter, p vs random: exact two-sided McNemar test of R@1 against the no-filter "
        "row and against the filter's random control (a hard filter's: as many maps of the same "
        "layer, drawn at random; a soft filter's: its weights permuted over the channels).");
  }
  if (any_floor) {
    table.notes.push_back(
        "(= floor): max F1 (paper) equals the row's floor 2a/(1+a), the F1 of accepting every "
        "query (a = correct best matches / evaluated queries, which is R@1 when every query has "
        "a true match), so it says nothing beyond R@1. The paper counts every rejected query as "
        "a false negative, which makes its F1 2 TP / (Q + TP) at every threshold: the maximum is "
        "always the floor (docs/metrics.md).");
  }
  return table;
}

}  // namespace vprfilter
