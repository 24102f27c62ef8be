// The experiment's sequence twins: the span the sequence runs over, and which test queries are
// evaluated.

#include "experiment/sequence_rows.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

using ::testing::ElementsAre;

TEST(SequenceRows, TheSpanCoversTheGapsBetweenTestQueries) {
  EXPECT_THAT(TestSpan({3, 4, 7}), ElementsAre(3, 4, 5, 6, 7));
  EXPECT_TRUE(TestSpan({}).empty());
}

// 16 query frames 10..25 against 16 references: query 10 + i sees reference i best. Test queries
// skip 15 and 16 (say, calibration frames): the sequence still runs through them.
TEST(SequenceRows, EvaluatesTheTestQueriesThatGetAMatch) {
  const int64_t n = 16;
  Tensor distances({n, n});
  for (int64_t q = 0; q < n; ++q) {
    for (int64_t r = 0; r < n; ++r) {
      distances.data()[q * n + r] =
          q == r ? 0.1f : 0.5f + 0.01f * static_cast<float>((q * 7 + r * 3) % 11);
    }
  }
  std::vector<int64_t> test;
  for (int64_t q = 10; q < 10 + n; ++q) {
    if (q != 15 && q != 16) test.push_back(q);
  }
  const std::vector<int64_t> span = TestSpan(test);
  ASSERT_EQ(span.size(), static_cast<size_t>(n));
  std::vector<std::vector<int64_t>> truth_rows;
  for (int64_t q : test) truth_rows.push_back({q - 10});
  const GroundTruth truth(n, truth_rows);
  SequenceOptions options;
  options.ds = 4;
  options.contrast_window = 4;
  options.uniqueness_window = 2;
  const nlohmann::json metrics = SequenceMetrics(distances, span, test, truth, options);
  // The centred sequence of 5 frames fits for span positions 2..13: test queries 10, 11 and
  // 24, 25 have none and are listed, not evaluated.
  EXPECT_THAT(metrics["sequence_unmatched"].get<std::vector<int64_t>>(),
              ElementsAre(10, 11, 24, 25));
  EXPECT_EQ(metrics.value("num_queries", 0), 10);
  EXPECT_DOUBLE_EQ(metrics.value("recall_at_1", 0.0), 1.0);  // the clean diagonal
  EXPECT_EQ(metrics["sequence"].value("placement", ""), "original");
  EXPECT_EQ(metrics["sequence"].value("ds_used", 0), 4);
  // Causal: the first ds frames have no sequence.
  options.placement = SequencePlacement::kCausal;
  const nlohmann::json causal = SequenceMetrics(distances, span, test, truth, options);
  EXPECT_THAT(causal["sequence_unmatched"].get<std::vector<int64_t>>(),
              ElementsAre(10, 11, 12, 13));
  EXPECT_THROW(SequenceMetrics(distances, {0, 1}, test, truth, options), Error);
}

}  // namespace
}  // namespace vprfilter::internal
