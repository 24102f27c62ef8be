// SAD distances by hand and against a naive loop (every tile and tail case of the kernel), SAD in
// blocked top-N matching, and the distance kinds.

#include "vprfilter/matching/distance.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "test_support.h"
#include "vprfilter/matching/top_matches.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;

// Integer values 0..255, as seqslam-pixels descriptors have: every float sum is exact.
Tensor IntegerRows(int64_t n, int64_t d, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> u(0, 255);
  Tensor t({n, d});
  for (int64_t i = 0; i < t.size(); ++i) t.data()[i] = static_cast<float>(u(rng));
  return t;
}

TEST(SadDistances, ByHand) {
  // q0 = (1, 2, 3), q1 = (0, 0, 0); r0 = (1, 2, 3), r1 = (4, 0, 3), r2 = (0, 5, -1).
  const Tensor q({2, 3}, {1, 2, 3, 0, 0, 0});
  const Tensor r({3, 3}, {1, 2, 3, 4, 0, 3, 0, 5, -1});
  const Tensor d = SadDistances(q, r);
  ASSERT_EQ(d.shape(), (Shape{2, 3}));
  // q0: |1-1|+|2-2|+|3-3| = 0, |1-4|+|2-0|+|3-3| = 5, |1-0|+|2-5|+|3+1| = 8;
  // q1: 1+2+3 = 6, 4+0+3 = 7, 0+5+1 = 6; each divided by D = 3.
  const std::vector<float> expected = {0.0f, 5.0f / 3, 8.0f / 3, 2.0f, 7.0f / 3, 2.0f};
  for (int i = 0; i < 6; ++i) EXPECT_FLOAT_EQ(d.data()[i], expected[i]) << i;
  EXPECT_EQ(Distances(DistanceKind::kSad, q, r).values(), d.values());
}

TEST(SadDistances, EqualsNaiveSumsForEveryTileAndTail) {
  // Query counts around the 4-query tile and the 32-query panel, odd reference counts, and
  // lengths with and without a tail of d % 8 values.
  for (const int64_t nq : {1, 3, 4, 5, 33}) {
    for (const int64_t nr : {1, 2, 7}) {
      for (const int64_t d : {1, 8, 13, 2048}) {
        const Tensor q = IntegerRows(nq, d, 11), r = IntegerRows(nr, d, 12);
        const Tensor got = SadDistances(q, r);
        for (int64_t i = 0; i < nq; ++i) {
          for (int64_t j = 0; j < nr; ++j) {
            double sum = 0;
            for (int64_t k = 0; k < d; ++k) {
              sum += std::abs(q.data()[i * d + k] - r.data()[j * d + k]);
            }
            ASSERT_EQ(got.data()[i * nr + j], static_cast<float>(sum / d))
                << nq << " x " << nr << " x " << d << " at " << i << "," << j;
          }
        }
      }
    }
  }
}

TEST(SadDistances, BlockedTopMatchesUseSad) {
  const Tensor q = IntegerRows(9, 40, 1), r = IntegerRows(50, 40, 2);
  for (const int64_t block : {1, 7, 4096}) {
    TopMatchOptions o;
    o.distance = DistanceKind::kSad;
    o.k = 5;
    o.window = 2;
    o.block_size = block;
    o.keep_distances = true;
    const TopMatchResult result = BlockedTopMatches(q, r, o);
    EXPECT_EQ(result.distances.values(), SadDistances(q, r).values());
    EXPECT_EQ(result.zero_norm_count, 0);
    const std::vector<QueryMatch> full = MatchPlaces(result.distances, 2, 5);
    for (size_t i = 0; i < full.size(); ++i) {
      EXPECT_EQ(result.matches[i].best, full[i].best);
      EXPECT_EQ(result.matches[i].top, full[i].top);
      EXPECT_DOUBLE_EQ(result.matches[i].quality, full[i].quality);
    }
  }
  // A zero row has no cosine meaning but a SAD one, and is not counted.
  Tensor zeros({1, 40}, 0.0f);
  TopMatchOptions o;
  o.distance = DistanceKind::kSad;
  const TopMatchResult z = BlockedTopMatches(zeros, r, o);
  EXPECT_EQ(z.zero_norm_count, 0);
  EXPECT_EQ(BlockedTopMatches(zeros, r, TopMatchOptions{}).zero_norm_count, 1);
}

TEST(DistanceKind, StringsDefaultsAndErrors) {
  EXPECT_STREQ(ToString(DistanceKind::kCosine), "cosine");
  EXPECT_STREQ(ToString(DistanceKind::kSad), "sad");
  EXPECT_EQ(DistanceKindFromString("sad"), DistanceKind::kSad);
  EXPECT_EQ(DistanceKindFromString("cosine"), DistanceKind::kCosine);
  EXPECT_THAT(testing::ErrorMessageOf([] { DistanceKindFromString("l2"); }),
              HasSubstr("'l2': expected cosine or sad"));
  EXPECT_EQ(TopMatchOptions{}.distance, DistanceKind::kCosine);
  EXPECT_EQ(DistanceFor(DescriptorKind::kCnn), DistanceKind::kCosine);
  EXPECT_EQ(DistanceFor(DescriptorKind::kSeqSlamPixels), DistanceKind::kSad);
  EXPECT_THAT(testing::ErrorMessageOf([] {
                SadDistances(Tensor({2, 3}), Tensor({2, 4}));
              }),
              HasSubstr("same D"));
}

}  // namespace
}  // namespace vprfilter
