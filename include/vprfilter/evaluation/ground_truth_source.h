#pragma once

// Where a ground truth comes from (method.md §8): one of the readers of ground_truth.h, chosen by
// kind, with the protocol record that summary.json keeps of it.

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/callbacks.h"
#include "vprfilter/evaluation/ground_truth.h"
#include "vprfilter/evaluation/place_matching.h"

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
  std::string mat_variable = kAuthorsMatVariable;
  // kGps: position CSV files of the references and the queries, and the match radius in metres.
  std::string reference_csv, query_csv;
  double radius_m = 0;

  // Error naming the field for a negative tolerance or radius, or a missing file name.
  void Check() const;
  // The relation over all num_references x num_queries, its shape checked (Error naming the file
  // and `compared`, what the shape is of: GroundTruth::CheckShape). kNone: Error.
  GroundTruth Load(int64_t num_references, int64_t num_queries,
                   const std::string& compared = "the descriptors") const;
  // {"source": ..., plus the kind's fields}, or null for kNone.
  nlohmann::json ToJson() const;
};

// "FILE.mat[:VAR]" as a kMat source; without ":VAR" the variable is mat_variable's default (the
// authors' name). A ':' before the extension belongs to the path, so only a suffix after ".mat:"
// names the variable. Error naming `what` for an empty variable name.
GroundTruthSource MatGroundTruthSource(const std::string& spec, const std::string& what);

// The ground truth as a user names it (the CLI's --gt-* flags, vprfilter.match's gt_* keywords):
// at most one source; an unset field is not given.
struct GroundTruthSpec {
  std::optional<int64_t> tolerance;   // frame-aligned traverses: |k - q| <= tolerance frames
  std::optional<std::string> matrix;  // MATLAB FILE.mat[:VAR] (MatGroundTruthSource)
  std::optional<std::string> npy;     // plain 2-D .npy, references x queries
  std::optional<std::string> csv;     // query,reference pairs or query,first,last ranges
  std::optional<std::pair<std::string, std::string>> gps;  // reference CSV, query CSV
  std::optional<double> radius_m;  // the GPS match radius: given exactly when gps is

  // The source given (kind kNone when none), Check()ed. Error naming the fields for more than
  // one source, gps without radius_m or radius_m without gps, or a bad value.
  GroundTruthSource ToSource() const;
};

// truth.Select(query_indices), warning (naming their original indices) about evaluated queries
// without any true match: they change what the metrics mean (method.md §7).
GroundTruth SelectEvaluatedQueries(const GroundTruth& truth,
                                   const std::vector<int64_t>& query_indices,
                                   const WarningCallback& warning);

// source.Load(num_references, num_queries), then SelectEvaluatedQueries.
GroundTruth LoadEvaluatedGroundTruth(const GroundTruthSource& source, int64_t num_references,
                                     int64_t num_queries, const std::vector<int64_t>& query_indices,
                                     const WarningCallback& warning);

// The quality window in reference frames when none is given: the frame tolerance, else
// kAuthorsQualityWindow.
int64_t DefaultQualityWindow(const GroundTruthSource& source);

// A relation over all queries with what an evaluation records of it: where it came from (summary
// .json's protocol.ground_truth) and the quality window used when none is given. FromSource reads
// one of the library's sources; a relation built in memory (Python's arrays and lists) brings its
// own record.
struct RecordedGroundTruth {
  GroundTruth truth;
  nlohmann::json record = nullptr;  // GroundTruthSource::ToJson(), or e.g. {"source": "array"}
  int64_t default_window = kAuthorsQualityWindow;  // DefaultQualityWindow of the source
  std::string what = "ground_truth";               // names it in shape errors

  // source.Load(num_references, num_queries, compared) with its record and default window.
  static RecordedGroundTruth FromSource(const GroundTruthSource& source, int64_t num_references,
                                        int64_t num_queries,
                                        const std::string& compared = "the descriptors");
};

}  // namespace vprfilter
