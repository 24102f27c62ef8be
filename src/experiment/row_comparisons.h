#pragma once

// Internal: the paired comparisons of the experiment's rows (docs/experiment.md, "Comparisons").

#include <string>
#include <vector>

#include "vprfilter/experiment/experiment.h"

namespace vprfilter::internal {

// The extraction layer whose no-filter row a baseline is compared with: the headline's, else the
// first of extraction_layers.
std::string BaselineComparisonLayer(const ExperimentConfig& config);

// Fills every row's vs_no_filter / no_filter_row and, for early filters, vs_random_control /
// random_control_row, from the rows' outcomes, with config.comparison. Two rows are paired on the
// test queries both evaluate (sequence twins may leave out different ones).
void CompareRows(const ExperimentConfig& config, std::vector<ExperimentRow>& rows);

}  // namespace vprfilter::internal
