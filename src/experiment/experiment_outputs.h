#pragma once

// Internal: the experiment's tables (markdown, CSV, JSON) and charts.

#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/experiment/experiment.h"

namespace vprfilter {

// "1 set", "3 sets".
std::string SetCount(int64_t sets);

// "" for a single-frame row, " + SeqSLAM" or " + SeqSLAM causal" for a sequence twin.
std::string MatchingSuffix(const ExperimentRow& row);

// `name` with every character other than [A-Za-z0-9_-] replaced by '_' (layer names in file names).
std::string FileSafe(std::string name);

namespace internal {
// A metric cell of the tables: four decimals, "n/a" for a missing or NaN (null) metric.
std::string MetricCell(const nlohmann::json& value);
// The metric columns of the tables: metric key, header.
const std::vector<std::pair<std::string, std::string>>& MetricColumns();
// The row's max F1 (paper) equals its f1_floor (MaxF1AtFloor).
bool MaxF1AtFloor(const ExperimentRow& row);
}  // namespace internal

// Writes the tables and charts into out_dir; returns the file names written (relative to out_dir).
std::vector<std::string> WriteExperimentOutputs(const ExperimentConfig& config,
                                                const ExperimentTestSet& test_set,
                                                const std::vector<ExperimentRow>& rows,
                                                const std::string& out_dir);

}  // namespace vprfilter
