// The streaming form of the causal placement: frame by frame equals the batch search bitwise.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "vprfilter/core/error.h"
#include "vprfilter/sequence/sequence_matcher.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;

Tensor Random(int64_t queries, int64_t refs, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Tensor t({queries, refs});
  for (int64_t q = 0; q < queries; ++q) {
    for (int64_t r = 0; r < refs; ++r) {
      t.data()[q * refs + r] = u(rng) + (std::abs(r - q) <= 1 ? 0.0f : 0.6f);
    }
  }
  return t;
}

void ExpectSame(const SequenceMatch& a, const SequenceMatch& b) {
  EXPECT_EQ(a.query, b.query);
  EXPECT_EQ(a.status, b.status);
  EXPECT_EQ(a.reference, b.reference);
  EXPECT_EQ(a.score, b.score);  // bitwise: the same operations in the same order
  EXPECT_EQ(a.uniqueness, b.uniqueness);
  EXPECT_EQ(a.velocity, b.velocity);
  EXPECT_EQ(a.top, b.top);
  EXPECT_EQ(a.top_scores, b.top_scores);
}

TEST(SequenceMatcher, StreamingEqualsBatchCausal) {
  const Tensor d = Random(50, 60, 3);
  for (const bool contrast : {true, false}) {
    SequenceOptions o;
    o.placement = SequencePlacement::kCausal;
    o.contrast_enhancement = contrast;
    o.vmin = 0.7;
    o.vmax = 1.3;
    const auto batch = MatchSequences(d, o, 7);
    SequenceMatcher stream(60, o, 7);
    int matched = 0;
    for (int64_t q = 0; q < 50; ++q) {
      SCOPED_TRACE(q);
      const SequenceMatch m = stream.Push(d.data() + q * 60, 60);
      ExpectSame(m, batch[q]);
      matched += m.matched();
    }
    EXPECT_EQ(matched, 50 - 10);  // every frame from ds on
    EXPECT_EQ(stream.frames(), 50);
  }
}

TEST(SequenceMatcher, ResetStartsANewStream) {
  const Tensor d = Random(30, 40, 5);
  SequenceOptions o;
  o.placement = SequencePlacement::kCausal;
  SequenceMatcher stream(40, o);
  for (int64_t q = 0; q < 30; ++q) stream.Push(d.data() + q * 40, 40);
  stream.Reset();
  EXPECT_EQ(stream.frames(), 0);
  // After a reset the stream behaves like a fresh one on frames 15.. of the matrix.
  Tensor tail({15, 40});
  std::copy(d.data() + 15 * 40, d.data() + 30 * 40, tail.data());
  const auto batch = MatchSequences(tail, o);
  SequenceMatcher copy = stream;  // copies carry the frames seen (none here)
  for (int64_t q = 0; q < 15; ++q) {
    ExpectSame(stream.Push(tail.data() + q * 40, 40), batch[q]);
    ExpectSame(copy.Push(tail.data() + q * 40, 40), batch[q]);
  }
}

TEST(SequenceMatcher, BadInput) {
  SequenceOptions o;
  EXPECT_THAT(
      [&] {
        try {
          SequenceMatcher m(10, o);
        } catch (const Error& e) {
          return std::string(e.what());
        }
        return std::string();
      }(),
      HasSubstr("SequenceOptions::placement must be causal for streaming"));
  o.placement = SequencePlacement::kCausal;
  SequenceMatcher m(4, o);
  const std::vector<float> three = {1, 2, 3};
  EXPECT_THROW(m.Push(three), Error);
  std::vector<float> bad = {1, 2, NAN, 4};
  try {
    m.Push(bad);
    FAIL();
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("the distance of query 0 to reference 2 is not finite"));
  }
  EXPECT_EQ(m.frames(), 0);  // a rejected frame is not counted
}

}  // namespace
}  // namespace vprfilter
