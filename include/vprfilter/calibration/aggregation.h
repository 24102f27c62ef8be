#pragma once

// Aggregation over calibration sets (method.md section 5): a channel's vote is the number of sets
// whose selection removed it; the final filter removes the channels with more than threshold x N
// votes.

#include <cstdint>
#include <vector>

#include "vprfilter/calibration/calibration_types.h"

namespace vprfilter {

// The paper's deployment threshold: vote > 0.66 N (strictly).
inline constexpr double kDefaultVoteThreshold = 0.66;

// votes[j] = number of sets whose selected_channels contain j, for j in [0, channels). Error if a
// set selects a channel outside that range or the same channel twice.
std::vector<int64_t> CountVotes(const std::vector<SetResult>& sets, int64_t channels);

// The channels whose vote is strictly greater than threshold x num_sets, in ascending order. The
// comparison allows 1e-9 of rounding, so that a vote equal to the decimal product (33 for 0.66 x
// 50) is never removed because 0.66 has no exact binary form. Error for num_sets < 1, a threshold
// outside [0, 1], or a negative vote.
std::vector<int64_t> ChannelsAboveVote(const std::vector<int64_t>& votes, int64_t num_sets,
                                       double threshold = kDefaultVoteThreshold);

}  // namespace vprfilter
