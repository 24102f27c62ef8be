#include "vprfilter/calibration/aggregation.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "vprfilter/core/error.h"

namespace vprfilter {

std::vector<int64_t> CountVotes(const std::vector<SetResult>& sets, int64_t channels) {
  if (channels < 1)
    throw Error("cannot count votes over " + std::to_string(channels) + " channels");
  std::vector<int64_t> votes(static_cast<size_t>(channels), 0);
  for (size_t s = 0; s < sets.size(); ++s) {
    // A set votes once per channel: a repeated channel means a broken result, not two votes.
    std::vector<bool> voted(static_cast<size_t>(channels), false);
    for (int64_t c : sets[s].selected_channels) {
      if (c < 0 || c >= channels) {
        throw Error("calibration set " + std::to_string(s) + " selected channel " +
                    std::to_string(c) + ", outside the layer's " + std::to_string(channels) +
                    " channels");
      }
      if (voted[c]) {
        throw Error("calibration set " + std::to_string(s) + " selected channel " +
                    std::to_string(c) + " twice");
      }
      voted[c] = true;
      ++votes[c];
    }
  }
  return votes;
}

std::vector<int64_t> ChannelsAboveVote(const std::vector<int64_t>& votes, int64_t num_sets,
                                       double threshold) {
  if (num_sets < 1) throw Error("vote aggregation needs at least one calibration set");
  if (!(threshold >= 0 && threshold <= 1)) {
    throw Error("vote threshold " + std::to_string(threshold) +
                ": expected a fraction of the calibration sets in [0, 1]");
  }
  const double bar = threshold * static_cast<double>(num_sets);
  // Relative slack well above double rounding (1e-16) and far below one vote.
  const double slack = 1e-9 * std::max(1.0, bar);
  std::vector<int64_t> removed;
  for (size_t j = 0; j < votes.size(); ++j) {
    if (votes[j] < 0) throw Error("channel " + std::to_string(j) + " has a negative vote count");
    if (static_cast<double>(votes[j]) > bar + slack) removed.push_back(static_cast<int64_t>(j));
  }
  return removed;
}

}  // namespace vprfilter
