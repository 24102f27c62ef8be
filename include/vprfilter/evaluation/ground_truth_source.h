#pragma once

// Where a ground truth comes from (method.md §8): one of the readers of ground_truth.h, chosen by
// kind, with the protocol record that summary.json keeps of it.

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/callbacks.h"
#include "vprfilter/evaluation/ground_truth.h"

namespace vprfilter {

enum class GroundTruthKind { kNone, kFrameTolerance, kMat, kNpy, kCsv, kGps };
// "none" | "frame_tolerance" | "mat" | "npy" | "csv" | "gps" (the protocol's "source" values).
const char* GroundTruthKindName(GroundTruthKind kind);
GroundTruthKind GroundTruthKindFromString(const std::string& name);

struct GroundTruthSource {
  GroundTruthKind kind = GroundTruthKind::kNone;
  // kFrameTolerance: reference k matches query q when |k - q| <= tolerance frames.
  int64_t tolerance = 0;
  // kMat, kNpy, kCsv: the file (references x queries; see ground_truth.h for each format).
  std::string file;
  // kMat: the variable holding the matrix; the authors' name.
  std::string mat_variable = "GPSMatrix";
  // kGps: position CSV files of the references and the queries, and the match radius in metres.
  std::string reference_csv, query_csv;
  double radius_m = 0;

  // Error naming the field for a negative tolerance or radius, or a missing file name.
  void Check() const;
  // The relation over all num_references x num_queries, its shape checked (Error naming the file).
  // kNone: Error.
  GroundTruth Load(int64_t num_references, int64_t num_queries) const;
  // {"source": ..., plus the kind's fields}, or null for kNone.
  nlohmann::json ToJson() const;
};

// source.Load(num_references, num_queries) restricted to `query_indices` (GroundTruth::Select),
// warning (naming their original indices) about evaluated queries without any true match: they
// change what the metrics mean (method.md §7).
GroundTruth LoadEvaluatedGroundTruth(const GroundTruthSource& source, int64_t num_references,
                                     int64_t num_queries, const std::vector<int64_t>& query_indices,
                                     const WarningCallback& warning);

// The quality window in reference frames when none is given: the frame tolerance, else 10 (the
// authors' value).
int64_t DefaultQualityWindow(const GroundTruthSource& source);

}  // namespace vprfilter
