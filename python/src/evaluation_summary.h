#pragma once

// The single place the bindings build a summary.json object, so that `vprfilter.evaluate` returns
// exactly what `vprfilter evaluate --out` writes. SummaryJson lives in the CLI today
// (tools/vprfilter/evaluation_outputs.cc, compiled into the module by python/CMakeLists.txt);
// when it moves into the library (include/vprfilter/evaluation/evaluation_outputs.h), change the
// include and the namespace here and drop that source from python/CMakeLists.txt.

#include <cstdint>
#include <vector>

#include <nlohmann/json.hpp>

#include "evaluation_outputs.h"
#include "vprfilter/evaluation/metrics.h"

namespace vprfilter::python {

inline nlohmann::json EvaluationSummary(const EvaluationReport& report,
                                        const nlohmann::json& protocol,
                                        const std::vector<int64_t>& query_indices) {
  return cli::SummaryJson(report, protocol, query_indices);
}

}  // namespace vprfilter::python
