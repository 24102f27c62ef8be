#pragma once

// Sequence matching (SeqSLAM) on any distance matrix, with the semantics of Sünderhauf's
// OpenSeqSLAM (2013; docs/sequence.md, method.md §11): local contrast enhancement over references,
// a search over straight trajectories of ds + 1 query frames with velocities vmin..vmax, and the
// uniqueness ratio outside a window. Results equal the original's on the same matrix.
//
// Orientation: our matrices are queries x references (row q = the distances of query q to every
// reference, as `match` writes distances.npy); OpenSeqSLAM's D is references x queries, so D is our
// matrix transposed. Everything here is indexed as ours, 0-based.

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/tensor.h"
#include "vprfilter/evaluation/place_matching.h"

namespace vprfilter {

// Where a query's sequence lies.
enum class SequencePlacement {
  // OpenSeqSLAM's: centred on the query (queries q - ds/2 .. q + ds/2), trajectories indexed by
  // their first reference, the match reported at first reference + ds/2. Needs future queries.
  kOriginal,
  // Ends at the query (queries q - ds .. q: only current and past frames, for online use),
  // trajectories indexed by their last reference, the match reported there.
  kCausal,
};
const char* ToString(SequencePlacement placement);                       // "original" | "causal"
SequencePlacement SequencePlacementFromString(const std::string& text);  // Error naming the value

// OpenSeqSLAM's parameters (defaultParameters.m) and their defaults. The original's `vskip` (0.1)
// and `Rrecent` (5) are never read by its code, so they have no field here: the velocities tried
// are move / ds for move = vmin * ds, vmin * ds + 1, ... <= vmax * ds (0.8, 0.9, ..., 1.2).
struct SequenceOptions {
  // Sequence length (params.matching.ds). An odd value is rounded up to even, as the original
  // does; a sequence covers ds + 1 query frames.
  int64_t ds = 10;
  // Velocities in references per query frame (params.matching.vmin / vmax); 0 <= vmin <= vmax.
  double vmin = 0.8;
  double vmax = 1.2;
  // Local contrast enhancement (params.DO_CONTRAST_ENHANCEMENT) over the references
  // r - R/2 .. r + R/2, clipped at the ends (params.contrastEnhancement.R; even, >= 2).
  bool contrast_enhancement = true;
  int64_t contrast_window = 10;
  // The uniqueness ratio divides the best score by the best score outside the indices
  // best - Rwindow/2 .. best + Rwindow/2 (params.matching.Rwindow; even, >= 0).
  int64_t uniqueness_window = 10;
  SequencePlacement placement = SequencePlacement::kOriginal;
  // OpenMP threads of the batch search; 0: the caller's setting.
  int num_threads = 0;

  // Error naming the field: ds < 2, vmin < 0, vmin > vmax, a non-finite velocity, an odd or too
  // small window, num_threads < 0.
  void Check() const;
  // ds as the search uses it (rounded up to even).
  int64_t EffectiveDs() const { return ds + ds % 2; }
};

// {"ds", "ds_used" (EffectiveDs), "vmin", "vmax", "contrast_enhancement", "contrast_window",
//  "uniqueness_window", "placement"}: the record summary.json's protocol keeps.
nlohmann::json SequenceOptionsToJson(const SequenceOptions& options);

// Why a query has no match.
enum class SequenceStatus {
  kMatched,
  kNoSequence,          // the sequence does not fit: too close to the start (or end) of the queries
  kNoFiniteTrajectory,  // every trajectory runs out of references or crosses a flat window
  kWindowCoversAll,     // no index lies outside the uniqueness window (the original fails here)
  kOutsideReferences,   // original placement: best start + ds/2 is past the last reference
};
const char* ToString(SequenceStatus status);  // "matched", "no_sequence", ...

struct SequenceMatch {
  int64_t query = 0;
  SequenceStatus status = SequenceStatus::kNoSequence;
  int64_t reference = -1;  // the matched reference (status kMatched), else -1
  // Sum of the best trajectory's enhanced distances (after the minimum shift); lower is better.
  double score = 0;
  // score / best score outside the window, in [0, 1]; lower = more distinctive (0 when every
  // index outside the window is unreachable, 1 for 0 / 0).
  double uniqueness = 0;
  double velocity = 0;  // the best trajectory's velocity (ties: the lowest)
  // The k references by score, best first (ties: lower reference); references no trajectory
  // reaches come last with score inf. Empty without a match.
  std::vector<int64_t> top;
  std::vector<float> top_scores;

  bool matched() const { return status == SequenceStatus::kMatched; }
};

// The contrast-enhanced matrix DD (queries x references): per query, each distance minus the mean
// over the references r - R/2 .. r + R/2 (clipped), divided by their standard deviation (N - 1).
// A window whose distances are all equal (std 0) gives NaN, as in the original. No minimum shift.
// Error for non-finite input (naming query and reference) or fewer than 2 references.
Tensor EnhanceContrast(const Tensor& distances, int64_t window, int num_threads = 0);

// One SequenceMatch per query (row) of the queries x references matrix, each listing up to k
// references. Parallel over queries (OpenMP). Error naming the field or position for bad options,
// a non-finite distance, fewer than ds + 1 queries, or fewer than 2 references.
std::vector<SequenceMatch> MatchSequences(const Tensor& distances, const SequenceOptions& options,
                                          int64_t k = kDefaultK);

// The evaluated queries: those of `query_indices` (indices into `matches`) that have a match, in
// order. The others must be left out of an evaluation (docs/sequence.md: they get no answer).
std::vector<int64_t> MatchedQueries(const std::vector<SequenceMatch>& matches,
                                    const std::vector<int64_t>& query_indices);

// The evaluation's form of matches[query_indices[i]]: QueryMatch i (query = i, as Evaluate wants
// it), best = reference, distance = score, quality = uniqueness, top and top_distances = top and
// top_scores. Error naming the query when one has no match or an index is out of range.
std::vector<QueryMatch> ToQueryMatches(const std::vector<SequenceMatch>& matches,
                                       const std::vector<int64_t>& query_indices);

}  // namespace vprfilter
