#pragma once

// The single place the bindings build a summary.json object, so that `vprfilter.evaluate` returns
// exactly what `vprfilter evaluate --out` writes (both call the library's SummaryJson).

#include <cstdint>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/evaluation/evaluation_outputs.h"
#include "vprfilter/evaluation/metrics.h"

namespace vprfilter::python {

inline nlohmann::json EvaluationSummary(const EvaluationReport& report,
                                        const nlohmann::json& protocol,
                                        const std::vector<int64_t>& query_indices) {
  return SummaryJson(report, protocol, query_indices);
}

}  // namespace vprfilter::python
