#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace vprfilter {

// The reference x query "same place" relation (method.md section 8). Stored per query as the sorted
// list of true reference indices (compressed sparse columns), because real ground truths are bands
// or small neighbourhoods: 2000 references x 100000 queries costs only the true entries.
class GroundTruth {
 public:
  GroundTruth() = default;
  // `matches_per_query[q]` lists the true references of query q, in any order, duplicates allowed;
  // every index must lie in 0..num_references-1 (Error otherwise).
  GroundTruth(int64_t num_references, const std::vector<std::vector<int64_t>>& matches_per_query);

  // Aligned traverses: reference k matches query q when |k - q| <= tolerance.
  static GroundTruth FromFrameTolerance(int64_t num_references, int64_t num_queries,
                                        int64_t tolerance);
  // Positions: CSV files with a header naming either `lat,lon` (degrees; haversine distance with
  // R = 6371000 m) or `easting,northing` (metres; Euclidean). Reference k matches query q when
  // their distance is <= radius_m. Both files must use the same kind of coordinates.
  static GroundTruth FromGps(const std::string& reference_csv, const std::string& query_csv,
                             double radius_m);

  int64_t num_references() const { return num_references_; }
  int64_t num_queries() const { return static_cast<int64_t>(offsets_.size()) - 1; }
  // Number of true (reference, query) entries.
  int64_t num_true() const { return static_cast<int64_t>(references_.size()); }

  bool IsMatch(int64_t reference, int64_t query) const;
  // Sorted true references of `query`.
  std::span<const int64_t> Matches(int64_t query) const;
  bool HasMatch(int64_t query) const { return !Matches(query).empty(); }
  // Queries that have no true reference at all, ascending.
  std::vector<int64_t> QueriesWithoutMatch() const;

  // The relation restricted to the listed queries, in that order (query i of the result is query
  // query_indices[i] of this one). Error for an index outside 0..num_queries-1.
  GroundTruth Select(const std::vector<int64_t>& query_indices) const;
  // The relation restricted to the listed references, renumbered in that order (reference i of
  // the result is reference reference_indices[i] of this one); true references not listed are
  // dropped. Error for an index outside 0..num_references-1 or listed twice.
  GroundTruth SelectReferences(const std::vector<int64_t>& reference_indices) const;

  // "4151 references x 4151 queries".
  std::string ShapeString() const;
  // Error stating both shapes unless this relation is num_references x num_queries; `what` says
  // where the ground truth came from (a file or flag), `compared` what the other shape is of
  // ("the descriptors", "the distance matrix"). A swapped shape is named as such.
  void CheckShape(int64_t num_references, int64_t num_queries, const std::string& what,
                  const std::string& compared = "the descriptors") const;

 private:
  int64_t num_references_ = 0;
  std::vector<int64_t> offsets_{
      0};  // query q's references: references_[offsets_[q]..offsets_[q+1])
  std::vector<int64_t> references_;
};

// The variable the authors' ground-truth .mat files hold their matrix in.
inline constexpr const char* kAuthorsMatVariable = "GPSMatrix";

// A MATLAB .mat file (v5 or v7.3) holding a references x queries matrix, sparse (the authors'
// GPSMatrix files) or dense numeric/logical; nonzero = true. Not transposed.
GroundTruth ReadMatGroundTruth(const std::string& path,
                               const std::string& variable = kAuthorsMatVariable);

// A plain 2-D .npy (references x queries, any numeric or bool dtype, not pickled); nonzero = true.
GroundTruth ReadNpyGroundTruth(const std::string& path);

// A CSV with a header, either `query,reference` (one true pair per line) or `query,first,last`
// (query matches references first..last inclusive), 0-based. The shape is num_references x
// num_queries; -1 infers it from the largest index + 1 (then trailing queries without a match
// cannot be represented, so pass the descriptor counts where known).
GroundTruth ReadCsvGroundTruth(const std::string& path, int64_t num_references = -1,
                               int64_t num_queries = -1);

}  // namespace vprfilter
