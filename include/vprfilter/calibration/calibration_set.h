#pragma once

// Construction of calibration sets (method.md section 4): which query, reference and negative
// images each greedy search uses. The exact procedure, including the random draws, is written down
// in docs/calibration_sets.md so that another implementation can reproduce the sets bit for bit.

#include <cstdint>
#include <map>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "vprfilter/calibration/calibration_types.h"
#include "vprfilter/core/index_range.h"

namespace vprfilter {

// How the sets are built. Defaults are the paper's (Nordland protocol).
struct CalibrationSetOptions {
  // Query indices (0-based, natural-sorted query folder), one set per entry, in this order.
  std::vector<int64_t> queries;
  // query -> matching reference index. Absent: frame-aligned traverses, d(i) = i.
  std::optional<std::map<int64_t, int64_t>> references;
  // Frames between the reference d(i) and the hard negative (default 50, the authors' Nordland
  // value). Random negatives are also more than this far from d(i).
  int64_t hard_offset = 50;
  // Random negatives per set, on top of the hard one (default 4: K = 5 negatives in all).
  int64_t random_negatives = 4;
  // Reference frames the random negatives are drawn from (default: the whole traverse).
  std::optional<IndexRange> negative_range;
  // Seed of the one std::mt19937_64 used for the whole run (default 1).
  uint64_t seed = 1;
  // Ground-truth tolerance in frames, when known: hard_offset must then be larger.
  std::optional<int64_t> gt_tolerance;
};

// Builds one set per query, in order, exactly as docs/calibration_sets.md describes. Errors (naming
// the CalibrationSetOptions field) for a query or reference out of range, a query missing from the
// pairs, a hard offset not larger than the tolerance, folders too short for the hard negative, a
// negative range outside the reference folder, or too few candidates for the random negatives.
std::vector<CalibrationSet> BuildCalibrationSets(const CalibrationSetOptions& options,
                                                 int64_t num_queries, int64_t num_references);

// Reads a CSV of query,reference pairs (header "query,reference", 0-based indices, one row per
// query). Errors name the file and the line.
std::map<int64_t, int64_t> ReadPairsCsv(const std::string& path);

// Reads explicit sets: no header, rows "query,reference,neg1,neg2,..." (0-based), every row the
// same length, at least one negative. Indices are checked against the folder sizes; negatives
// must differ from each other and from the reference and, when `gt_tolerance` is given, be more
// than that many frames from the reference. Errors name the file and the line.
std::vector<CalibrationSet> ReadSetsCsv(const std::string& path, int64_t num_queries,
                                        int64_t num_references,
                                        std::optional<int64_t> gt_tolerance = std::nullopt);

// --- The documented random mapping (docs/calibration_sets.md, "Random draws") ---

// An index in [0, n) from 64-bit outputs of `rng`, unbiased by rejection: draw x; reject while
// x >= floor(2^64 / n) * n; return x % n. Also used by the random control filter.
uint64_t UniformIndex(std::mt19937_64& rng, uint64_t n);

// `count` distinct elements of `candidates`, uniformly, by a partial Fisher-Yates shuffle over
// the list as given (callers pass it sorted): for t = 0 .. count-1, swap element t with element
// t + UniformIndex(rng, size - t) and emit element t. Result in draw order.
std::vector<int64_t> SampleWithoutReplacement(std::vector<int64_t> candidates, int64_t count,
                                              std::mt19937_64& rng);

}  // namespace vprfilter
