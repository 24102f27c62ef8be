#pragma once

// The pieces the batch search (seqslam.cc) and the streaming one (sequence_matcher.cc) share, so
// that both compute every value by the same operations in the same order: their results are
// bitwise equal.

#include <cstdint>
#include <vector>

#include "vprfilter/sequence/seqslam.h"

namespace vprfilter::internal {

// The straight trajectories of one search. A trajectory with velocity index k passes, at the
// sequence's t-th query (t = 0..ds), through reference index + offsets[k][t]; `index` is the first
// reference (original placement) or the last one (causal).
struct Trajectories {
  int64_t ds = 0;    // effective (even)
  int64_t half = 0;  // ds / 2
  bool causal = false;
  std::vector<double> velocities;             // ascending
  std::vector<std::vector<int64_t>> offsets;  // [velocity][t]
  // +inf cells a padded row needs before and after its references, so that a trajectory running
  // out of references reads +inf (the original appends one row of inf after the last reference).
  int64_t front = 0, back = 0;

  int64_t stride(int64_t refs) const { return front + refs + back; }
  // Indices searched: the original's starts run to refs (its inf row is a start too).
  int64_t num_indices(int64_t refs) const { return causal ? refs : refs + 1; }
  // Sequence of query q: queries first_query(q) .. first_query(q) + ds.
  int64_t first_query(int64_t q) const { return causal ? q - ds : q - half; }
};
Trajectories MakeTrajectories(const SequenceOptions& options);

// Error naming `what`, the query and the reference of the first non-finite distance of `row`.
void CheckFiniteRow(const float* row, int64_t refs, int64_t query, const char* what);

// The enhanced row (docs/sequence.md): NaN where the window's standard deviation is 0.
void EnhanceRow(const float* row, int64_t refs, int64_t window, float* out);

// One query's row as the search reads it: `padded` (trajectories.stride(refs) values) gets +inf
// padding around the enhanced (or, without contrast enhancement, raw) distances, NaN replaced by
// +inf (a NaN cell makes every sum through it NaN, which the original's min skips: the same as
// +inf). Returns the row's smallest finite value (+inf if none) for the minimum shift.
float PrepareRow(const float* row, int64_t refs, const SequenceOptions& options,
                 const Trajectories& trajectories, float* padded);

struct SearchWorkspace {
  std::vector<double> sums, best;
  std::vector<int64_t> order;
};

// The match of the query whose sequence rows (padded, in query order) are rows[0..ds]; `shift`
// is subtracted from every cell (the minimum shift). Never throws for valid input.
SequenceMatch SearchSequence(const float* const* rows, int64_t query, int64_t refs, double shift,
                             const Trajectories& trajectories, const SequenceOptions& options,
                             int64_t k, SearchWorkspace& workspace);

// Error naming the field when the matrix is too small for the options.
void CheckShape(int64_t queries, int64_t refs, const SequenceOptions& options, bool streaming);

}  // namespace vprfilter::internal
