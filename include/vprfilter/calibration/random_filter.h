#pragma once

// The random control filter (issue #3, method.md section 9): as many maps as a calibrated filter
// removes, from the same layer, chosen uniformly at random. It should do worse than the calibrated
// filter; if it does not, the calibration found nothing the count alone does not explain.

#include <cstdint>
#include <optional>
#include <string>

#include "vprfilter/filtering/feature_map_filter.h"

namespace vprfilter {

struct RandomFilterOptions {
  uint64_t seed = 1;
  // The layer's channel count when `like` lacks "channels" (e.g. a hand-written filter).
  std::optional<int64_t> channels;
};

// Draws |like.removed_channels| distinct channels from [0, C) (C = like's "channels" or
// options.channels; they must agree when both are given) with std::mt19937_64(seed) and the
// documented partial Fisher-Yates of docs/calibration_sets.md over 0..C-1; the result is sorted
// ascending. Copies filter_layer, and "extract_layer" and "model" when present; records
// "channels", "random_control": {"like": like_path, "seed": seed} and "tool_version".
// Error naming `like_path` when the channel count is unknown or smaller than the removed count.
FeatureMapFilter MakeRandomFilter(const FeatureMapFilter& like, const std::string& like_path,
                                  const RandomFilterOptions& options);

// The random control of a soft filter: the same weights over the same layer, permuted over the
// channels by the draw of all C channels above (std::mt19937_64(seed), partial Fisher-Yates of
// length C): weight k of the result is like.channel_weights[order[k]]. Its removed channels (a
// soft filter has none) are left empty. Records "random_control": {"like", "seed", "permuted":
// true} as MakeRandomFilter. Error naming `like_path` when `like` has no weights.
FeatureMapFilter MakePermutedSoftFilter(const FeatureMapFilter& like, const std::string& like_path,
                                        uint64_t seed);

}  // namespace vprfilter
