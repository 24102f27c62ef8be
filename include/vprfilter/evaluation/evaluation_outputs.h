#pragma once

// The files `match`, `evaluate` and the Python `evaluate` produce (formats in docs/cli.md). Every
// file is written atomically, so a failed run never leaves a half-written one.

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/evaluation/ground_truth.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/evaluation/place_matching.h"

namespace vprfilter {

// Creates `dir` (and parents) if needed; Error naming `what` and `dir` when it is a file or
// cannot be made.
void PrepareOutputDir(const std::string& dir, const std::string& what = "output folder");

// The protocol record every summary.json keeps: {"ground_truth": ..., "window": w, "queries":
// "S:T:E" or "all", "query_indices": [...]}; each caller adds its sources, distance and filter.
nlohmann::json EvaluationProtocol(const nlohmann::json& ground_truth, int64_t window,
                                  const std::string& queries,
                                  const std::vector<int64_t>& query_indices);

// summary.json: MetricsToJson plus "queries_without_match" as original query indices
// (`query_indices[i]` is the original index of evaluated query i) and "protocol".
nlohmann::json SummaryJson(const EvaluationReport& report, const nlohmann::json& protocol,
                           const std::vector<int64_t>& query_indices);

// threshold,precision,recall,tp,fp,fn (NaN written as "nan").
void WritePrCsv(const std::string& path, const PrCurve& curve);

// query,best_reference,distance,quality[,correct],top: query is the original index, top the
// `k` nearest references separated by spaces; correct (0/1) only when `truth` is given.
void WriteMatchesCsv(const std::string& path, const std::vector<QueryMatch>& matches,
                     const std::vector<int64_t>& query_indices, const GroundTruth* truth,
                     int64_t k);

// summary.json (pretty-printed, NaN as null), pr_paper.csv and pr_standard.csv in `dir`.
void WriteEvaluationFiles(const std::string& dir, const nlohmann::json& summary,
                          const EvaluationReport& report);

// A short human-readable table of the headline metrics (lines ending in '\n').
std::string FormatMetrics(const EvaluationReport& report);

}  // namespace vprfilter
