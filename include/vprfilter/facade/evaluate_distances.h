#pragma once

// The evaluation behind `vprfilter evaluate` and vprfilter.evaluate (method.md §6-8): the queries
// asked for are matched (their kMaxRecallN nearest references, which Recall@20 needs) in a
// distance matrix or between two descriptor files, evaluated against a ground truth, and
// summary.json's object built (and, with an output folder, written with the PR files).

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/callbacks.h"
#include "vprfilter/evaluation/ground_truth_source.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/evaluation/place_matching.h"
#include "vprfilter/matching/distance.h"

namespace vprfilter {

// What every evaluation takes, whatever it matches.
struct EvaluationOptions {
  // Quality exclusion window in reference frames; default: the ground truth's
  // (DefaultQualityWindow: the frame tolerance, else the authors' value).
  std::optional<int64_t> window;
  // Evaluate only the queries "S:T:E" (0-based, END included; ParseIndexRange); outputs keep this
  // order and name the original index. Empty: all.
  std::string queries;
  // summary.json, pr_paper.csv and pr_standard.csv (the folder created); empty: nothing written.
  std::string out_dir;
  WarningCallback warning;  // queries without a true match, zero-norm descriptors

  // Error naming the field for a negative window or a malformed query subset.
  void Check() const;
};

// `vprfilter evaluate`'s inputs: a distance matrix file, or two descriptor files.
struct EvaluateFilesOptions {
  // A queries x references distance matrix .npy (any distance, lower = closer; evaluated as given,
  // recorded as distance "given") ...
  std::string distances;
  // ... or query (Q x D) and reference (R x D) descriptors, each a .npy or a descriptor store
  // manifest (.json; matched from its memory-mapped shards, never holding the full matrix).
  std::string query_descriptors, reference_descriptors;
  // How the descriptors are compared; default cosine. Not for `distances`.
  std::optional<DistanceKind> distance;
  GroundTruthSource ground_truth;  // required
  EvaluationOptions evaluation;

  // Error naming the fields: not exactly one of distances or both descriptor files, a distance
  // with `distances`, no ground truth, and EvaluationOptions::Check's.
  void Check() const;
};

struct DistanceEvaluation {
  std::vector<int64_t> query_indices;  // original index of each evaluated query
  std::vector<QueryMatch> matches;     // one per evaluated query
  EvaluationReport report;
  nlohmann::json summary;  // what summary.json holds
};

DistanceEvaluation EvaluateFiles(const EvaluateFilesOptions& options);

// A row-major num_queries x num_references distance matrix held by the caller (only the evaluated
// rows are copied) against `truth` over all its queries (shape checked, Error naming truth.what).
// `sources` is the protocol's record of where the matrix came from; its distance is "given".
DistanceEvaluation EvaluateDistanceMatrix(const float* distances, int64_t num_queries,
                                          int64_t num_references, const RecordedGroundTruth& truth,
                                          const nlohmann::json& sources,
                                          const EvaluationOptions& options);

}  // namespace vprfilter
