#include "row_comparisons.h"

#include <optional>
#include <string>

#include "vprfilter/sequence/seqslam.h"

namespace vprfilter::internal {
namespace {

// Rows compare only with rows of the same matching: single frame, or the same SeqSLAM options.
std::string Matching(const ExperimentRow& r) {
  return r.sequence ? SequenceOptionsToJson(*r.sequence).dump() : "";
}

// The row of `kind` at extraction layer `e` with `filter` and the matching of `like`; -1 if none.
int64_t Find(const std::vector<ExperimentRow>& rows, ExperimentRowKind kind, const std::string& e,
             const std::string& filter, const ExperimentRow& like) {
  for (size_t i = 0; i < rows.size(); ++i) {
    const ExperimentRow& r = rows[i];
    if (r.kind == kind && r.extraction_layer == e && r.filter_layer == filter &&
        Matching(r) == Matching(like)) {
      return static_cast<int64_t>(i);
    }
  }
  return -1;
}

std::optional<PairedComparison> Compare(const ExperimentRow& a, const ExperimentRow& b,
                                        const PairedBootstrapOptions& options) {
  const auto [pa, pb] = CommonQueries(a.outcomes, b.outcomes);
  if (pa.size() == 0) return std::nullopt;
  return ComparePaired(pa, pb, options);
}

}  // namespace

std::string BaselineComparisonLayer(const ExperimentConfig& config) {
  if (!config.headline_extraction_layer.empty()) return config.headline_extraction_layer;
  return config.extraction_layers.empty() ? "" : config.extraction_layers.front();
}

void CompareRows(const ExperimentConfig& config, std::vector<ExperimentRow>& rows) {
  // A baseline has no extraction layer of the grid: it is compared with the headline's no-filter
  // row, or the first extraction layer's.
  const std::string baseline_layer = BaselineComparisonLayer(config);
  for (ExperimentRow& row : rows) {
    if (row.kind == ExperimentRowKind::kNone) continue;
    const std::string& e =
        row.kind == ExperimentRowKind::kBaseline ? baseline_layer : row.extraction_layer;
    row.no_filter_row = Find(rows, ExperimentRowKind::kNone, e, "", row);
    if (row.no_filter_row >= 0) {
      row.vs_no_filter = Compare(rows[row.no_filter_row], row, config.comparison);
      if (!row.vs_no_filter) row.no_filter_row = -1;
    }
    const bool hard =
        row.kind == ExperimentRowKind::kEarly || row.kind == ExperimentRowKind::kSoftHard;
    if (hard || row.kind == ExperimentRowKind::kSoft) {
      const ExperimentRowKind control =
          hard ? ExperimentRowKind::kRandom : ExperimentRowKind::kSoftRandom;
      row.random_control_row = Find(rows, control, row.extraction_layer, row.filter_layer, row);
      if (row.random_control_row >= 0) {
        row.vs_random_control = Compare(rows[row.random_control_row], row, config.comparison);
        if (!row.vs_random_control) row.random_control_row = -1;
      }
    }
  }
}

}  // namespace vprfilter::internal
