#include "vprfilter/facade/evaluate_distances.h"

#include <algorithm>
#include <utility>

#include <fmt/format.h>

#include "vprfilter/core/error.h"
#include "vprfilter/core/index_range.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/descriptors/descriptor_store.h"
#include "vprfilter/evaluation/evaluation_outputs.h"
#include "vprfilter/matching/top_matches.h"

namespace vprfilter {
namespace {

// Rows `indices` of a row-major matrix of `cols` columns, in that order.
Tensor SelectRows(const float* matrix, int64_t cols, const std::vector<int64_t>& indices) {
  Tensor rows({static_cast<int64_t>(indices.size()), cols});
  for (size_t i = 0; i < indices.size(); ++i) {
    std::copy_n(matrix + indices[i] * cols, cols, rows.data() + i * cols);
  }
  return rows;
}

// A descriptor file: a .npy read whole, or a descriptor store manifest (.json) whose shards stay
// memory-mapped and are matched in place.
struct Descriptors {
  std::optional<DescriptorStore> store;
  Tensor matrix;  // the .npy
  Shape shape;

  Descriptors(const std::string& path, const std::string& field) {
    if (IsDescriptorManifest(path)) {
      store = DescriptorStore::Open(path);
      shape = {store->rows(), store->dim()};
    } else {
      matrix = ReadNpy(path);
      shape = matrix.shape();
    }
    if (shape.size() != 2) {
      throw Error(field + " " + path + ": expected N x D descriptors, got " + ShapeToString(shape));
    }
  }
  Tensor Rows(const std::vector<int64_t>& indices) const {
    return store ? store->ReadRows(indices) : SelectRows(matrix.data(), shape[1], indices);
  }
  ReferenceRows AsReferences() const {
    if (!store) return ReferenceRows(matrix);
    ReferenceRows rows(store->dim());
    for (const DescriptorShard& shard : store->shards()) rows.Append(shard.data, shard.rows);
    return rows;
  }
};

// The steps after matching, the same for every input: metrics, summary.json and its files.
DistanceEvaluation Finish(std::vector<int64_t> query_indices, std::vector<QueryMatch> matches,
                          const GroundTruth& selected, nlohmann::json protocol,
                          const EvaluationOptions& o) {
  DistanceEvaluation e;
  e.query_indices = std::move(query_indices);
  e.matches = std::move(matches);
  e.report = Evaluate(e.matches, selected);
  protocol["filter"] = nullptr;  // descriptors and distances are evaluated as given
  e.summary = SummaryJson(e.report, protocol, e.query_indices);
  if (!o.out_dir.empty()) {
    PrepareOutputDir(o.out_dir, "EvaluationOptions::out_dir");
    WriteEvaluationFiles(o.out_dir, e.summary, e.report);
  }
  return e;
}

}  // namespace

void EvaluationOptions::Check() const {
  if (window && *window < 0) {
    throw Error("EvaluationOptions::window must be >= 0, got " + std::to_string(*window));
  }
  if (!queries.empty()) ParseIndexRange(queries, "EvaluationOptions::queries");
}

void EvaluateFilesOptions::Check() const {
  const bool descriptors = !query_descriptors.empty() || !reference_descriptors.empty();
  if (distances.empty() == !descriptors) {
    throw Error(
        "give either EvaluateFilesOptions::distances or both "
        "EvaluateFilesOptions::query_descriptors and EvaluateFilesOptions::reference_descriptors");
  }
  if (descriptors && (query_descriptors.empty() || reference_descriptors.empty())) {
    throw Error(
        "EvaluateFilesOptions::query_descriptors and EvaluateFilesOptions::reference_descriptors "
        "go together");
  }
  if (!distances.empty() && distance) {
    throw Error(
        "EvaluateFilesOptions::distance applies to EvaluateFilesOptions::query_descriptors and "
        "EvaluateFilesOptions::reference_descriptors, not to EvaluateFilesOptions::distances");
  }
  if (ground_truth.kind == GroundTruthKind::kNone) {
    throw Error("evaluating needs a ground truth: give EvaluateFilesOptions::ground_truth");
  }
  ground_truth.Check();
  evaluation.Check();
}

DistanceEvaluation EvaluateDistanceMatrix(const float* distances, int64_t num_queries,
                                          int64_t num_references, const RecordedGroundTruth& truth,
                                          const nlohmann::json& sources,
                                          const EvaluationOptions& o) {
  o.Check();
  if (num_queries < 0 || num_references < 0 || (distances == nullptr && num_queries > 0)) {
    throw Error(fmt::format(
        "EvaluateDistanceMatrix: distances must point at num_queries x num_references floats, "
        "got {} x {}{}",
        num_queries, num_references, distances == nullptr ? " and no data" : ""));
  }
  truth.truth.CheckShape(num_references, num_queries, truth.what, "the distance matrix");
  std::vector<int64_t> indices =
      SelectQueryIndices(o.queries, num_queries, "EvaluationOptions::queries");
  const GroundTruth selected = SelectEvaluatedQueries(truth.truth, indices, o.warning);
  const int64_t window = o.window.value_or(truth.default_window);
  std::vector<QueryMatch> matches =
      MatchPlaces(SelectRows(distances, num_references, indices), window, kMaxRecallN);
  nlohmann::json protocol = EvaluationProtocol(truth.record, window, o.queries, indices);
  protocol["sources"] = sources;
  protocol["distance"] = "given";  // whatever produced the matrix
  return Finish(std::move(indices), std::move(matches), selected, std::move(protocol), o);
}

DistanceEvaluation EvaluateFiles(const EvaluateFilesOptions& options) {
  options.Check();
  const EvaluationOptions& o = options.evaluation;
  if (!options.distances.empty()) {
    const Tensor all = ReadNpy(options.distances);
    if (all.rank() != 2) {
      throw Error("EvaluateFilesOptions::distances " + options.distances +
                  ": expected a queries x references matrix, got " + ShapeToString(all.shape()));
    }
    // The subset is checked before the ground truth is read.
    SelectQueryIndices(o.queries, all.dim(0), "EvaluationOptions::queries");
    return EvaluateDistanceMatrix(
        all.data(), all.dim(0), all.dim(1),
        RecordedGroundTruth::FromSource(options.ground_truth, all.dim(1), all.dim(0),
                                        "the distance matrix"),
        {{"distances", options.distances}}, o);
  }
  const Descriptors queries(options.query_descriptors, "EvaluateFilesOptions::query_descriptors");
  const Descriptors references(options.reference_descriptors,
                               "EvaluateFilesOptions::reference_descriptors");
  if (queries.shape[1] != references.shape[1]) {
    throw Error("EvaluateFilesOptions::query_descriptors " + options.query_descriptors + " (" +
                ShapeToString(queries.shape) +
                ") and EvaluateFilesOptions::reference_descriptors " +
                options.reference_descriptors + " (" + ShapeToString(references.shape) +
                ") must be N x D with the same D");
  }
  if (queries.store && references.store) {
    const std::string difference = SourceDifference(*queries.store, *references.store);
    if (!difference.empty()) {
      throw Error("EvaluateFilesOptions::query_descriptors " + options.query_descriptors +
                  " and EvaluateFilesOptions::reference_descriptors " +
                  options.reference_descriptors +
                  " hold descriptors made differently: " + difference);
    }
  }
  std::vector<int64_t> indices =
      SelectQueryIndices(o.queries, queries.shape[0], "EvaluationOptions::queries");
  const GroundTruth selected = LoadEvaluatedGroundTruth(options.ground_truth, references.shape[0],
                                                        queries.shape[0], indices, o.warning);
  TopMatchOptions match;
  match.k = kMaxRecallN;
  match.window = o.window.value_or(DefaultQualityWindow(options.ground_truth));
  match.distance = options.distance.value_or(match.distance);
  // Blocked, so evaluating against 100,000 references never holds the full matrix; a store is
  // matched shard by shard in place, identical to its concatenated matrix.
  TopMatchResult result =
      BlockedTopMatches(queries.Rows(indices), references.AsReferences(), match);
  if (result.zero_norm_count > 0) {
    Warn(o.warning, fmt::format("{} zero-norm descriptors (distance 1 to everything)",
                                result.zero_norm_count));
  }
  nlohmann::json protocol =
      EvaluationProtocol(options.ground_truth.ToJson(), match.window, o.queries, indices);
  protocol["sources"] = {{"query_descriptors", options.query_descriptors},
                         {"reference_descriptors", options.reference_descriptors}};
  protocol["distance"] = ToString(match.distance);
  return Finish(std::move(indices), std::move(result.matches), selected, std::move(protocol), o);
}

}  // namespace vprfilter
