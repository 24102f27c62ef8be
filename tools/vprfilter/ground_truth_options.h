#pragma once

// The ground-truth flags shared by `match` and `evaluate` (method.md §8), plus --window and
// --queries, which only make sense together with them.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "vprfilter/evaluation/ground_truth.h"
#include "vprfilter/evaluation/ground_truth_source.h"

namespace vprfilter::cli {

struct GroundTruthFlags {
  int64_t tolerance = 0;
  std::string matrix;  // FILE.mat[:VAR]
  std::string npy, csv;
  std::vector<std::string> gps;  // REF.csv QUERY.csv
  double radius = 0;
  int64_t window = 0;
  std::string queries;  // S:T:E
  CLI::Option *tolerance_option = nullptr, *radius_option = nullptr, *window_option = nullptr;

  // The flags given, as the library's GroundTruthSpec, which chooses and checks the source.
  GroundTruthSpec ToSpec() const;
  bool HasGroundTruth() const;
  // ToSpec().ToSource(): kind kNone when none was given; Error for conflicting flags.
  GroundTruthSource ToSource() const;
  // --window, else the frame tolerance, else 10 (the authors' value; method.md §8).
  int64_t Window() const;
  // The original query indices evaluated, in order: --queries, else 0..num_queries-1. Error naming
  // --queries when an index is >= num_queries.
  std::vector<int64_t> QueryIndices(int64_t num_queries) const;
  // The ground truth over all num_references x num_queries (shape checked, Error naming the file or
  // flag), restricted to `query_indices`; nullopt when no source was given. Also Error for more
  // than one source or --radius without --gt-gps. Always warns on stderr naming the queries
  // (original indices) without any true match: they change what the metrics mean (method.md §7).
  std::optional<GroundTruth> Load(int64_t num_references, int64_t num_queries,
                                  const std::vector<int64_t>& query_indices) const;
  // {"ground_truth": {...source...}, "window": w, "queries": "S:T:E" or "all",
  //  "query_indices": [...]} for summary.json's "protocol".
  nlohmann::json ProtocolJson(const std::vector<int64_t>& query_indices) const;
  // Checks that can be made before any file is read (conflicting sources, --radius alone).
  void Validate() const;
};

void AddGroundTruthFlags(CLI::App& command, GroundTruthFlags& flags);

}  // namespace vprfilter::cli
