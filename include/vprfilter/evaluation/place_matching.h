#pragma once

#include <cstdint>
#include <vector>

#include "vprfilter/core/tensor.h"

namespace vprfilter {

// Nearest references listed per query (QueryMatch::top) when the caller does not ask for
// another k: the default of MatchPlaces, BlockedTopMatches, sequence matching and `match` (CLI
// and Python). A localization lists fewer (PlaceSearchOptions::k).
inline constexpr int64_t kDefaultK = 20;

// The single-frame place recognition result of one query (method.md section 6).
struct QueryMatch {
  int64_t query = 0;                 // row of the distance matrix
  int64_t best = 0;                  // reference with the lowest distance (ties: lowest index)
  std::vector<int64_t> top;          // the k nearest references, nearest first (ties: lower index)
  float distance = 0;                // distance to `best` (cosine, or SAD for seqslam-pixels)
  double quality = 0;                // log(O_m) / log(O2) in [0, 1]; lower = more confident
  std::vector<float> top_distances;  // the distances of `top`
};

// The paper's normalisation constants (method.md section 6).
inline constexpr double kQualityEps = 0.001;
inline constexpr double kQualityFloor = 0.1;  // normalised scores below it become eps
inline constexpr double kQualityBest = 0.999;
// The quality exclusion window in reference frames that the authors used (method.md section 6):
// the default wherever no ground-truth frame tolerance gives one.
inline constexpr int64_t kAuthorsQualityWindow = 10;

// Matches every query (row) of a queries x references distance matrix (any distance, lower =
// closer: cosine, SAD): best reference, quality with the exclusion window [best - window,
// best + window] (reference indices) and the k nearest references (fewer when there are
// fewer references). Parallel over queries (OpenMP). Error for a non-2-D matrix, no references,
// a negative window or k, or a non-finite distance (naming its query and reference).
std::vector<QueryMatch> MatchPlaces(const Tensor& distances, int64_t window, int64_t k = kDefaultK);

}  // namespace vprfilter
