#include "vprfilter/calibration/aggregation.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;

SetResult Selecting(std::vector<int64_t> channels) {
  SetResult result;
  result.selected_channels = std::move(channels);
  return result;
}

TEST(AggregationTest, CountsOneVotePerSetAndChannel) {
  const std::vector<SetResult> sets = {Selecting({3, 0, 5}), Selecting({5, 1}), Selecting({5})};
  EXPECT_THAT(CountVotes(sets, 6), ElementsAre(1, 1, 0, 1, 0, 3));
  EXPECT_THAT(CountVotes({}, 3), ElementsAre(0, 0, 0));
}

TEST(AggregationTest, RejectsBrokenSelections) {
  EXPECT_THROW(CountVotes({Selecting({6})}, 6), Error);
  EXPECT_THROW(CountVotes({Selecting({-1})}, 6), Error);
  try {
    CountVotes({Selecting({1}), Selecting({2, 2})}, 6);
    FAIL();
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("calibration set 1 selected channel 2 twice"));
  }
}

// method.md §5: strictly greater than 0.66 N. With N = 50, 33 votes (exactly 0.66 x 50) stay, 34
// go: the authors' shipped Nordland file gives 64 maps this way, 68 with ">=".
TEST(AggregationTest, ThresholdIsStrict) {
  std::vector<int64_t> votes = {33, 34, 0, 50, 32};
  EXPECT_THAT(ChannelsAboveVote(votes, 50), ElementsAre(1, 3));
  EXPECT_THAT(ChannelsAboveVote(votes, 50, 0.66), ElementsAre(1, 3));
}

TEST(AggregationTest, ExactDecimalProductsAreNotRemovedWhateverTheRounding) {
  // For every N where 0.66 N is a whole number, a vote equal to it must stay.
  for (int64_t n = 50; n <= 5000; n += 50) {
    const int64_t bar = n * 66 / 100;
    EXPECT_THAT(ChannelsAboveVote({bar, bar + 1}, n, 0.66), ElementsAre(1)) << "N = " << n;
  }
  // Also for thresholds with no exact binary form on both sides of the rounding.
  for (int64_t n = 10; n <= 1000; n += 10) {
    for (int t = 1; t < 10; ++t) {
      const int64_t bar = n * t / 10;
      EXPECT_THAT(ChannelsAboveVote({bar, bar + 1}, n, t / 10.0), ElementsAre(1))
          << "N = " << n << " threshold 0." << t;
    }
  }
}

TEST(AggregationTest, AscendingOrderAndEdgeThresholds) {
  const std::vector<int64_t> votes = {5, 0, 5, 1};
  EXPECT_THAT(ChannelsAboveVote(votes, 5, 0.0), ElementsAre(0, 2, 3));
  EXPECT_THAT(ChannelsAboveVote(votes, 5, 1.0), IsEmpty());
  EXPECT_THAT(ChannelsAboveVote(votes, 5, 0.5), ElementsAre(0, 2));
}

TEST(AggregationTest, RejectsBadArguments) {
  EXPECT_THROW(ChannelsAboveVote({1}, 0), Error);
  EXPECT_THROW(ChannelsAboveVote({1}, 5, 1.5), Error);
  EXPECT_THROW(ChannelsAboveVote({1}, 5, -0.1), Error);
  EXPECT_THROW(ChannelsAboveVote({-1}, 5), Error);
}

}  // namespace
}  // namespace vprfilter
