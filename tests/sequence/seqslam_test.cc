// Sequence matching (OpenSeqSLAM semantics, docs/sequence.md): hand-computed cases, the naive
// line-by-line translation of the MATLAB code on random matrices, values computed by the original
// MATLAB code itself (GNU Octave 7.3), and bad input.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <random>

#include "seqslam_naive.h"
#include "vprfilter/core/error.h"
#include "vprfilter/sequence/seqslam.h"
#include "vprfilter/sequence/sequence_json.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;

Tensor Matrix(int64_t queries, int64_t refs, const std::function<float(int64_t, int64_t)>& f) {
  Tensor t({queries, refs});
  for (int64_t q = 0; q < queries; ++q)
    for (int64_t r = 0; r < refs; ++r) t.data()[q * refs + r] = f(q, r);
  return t;
}

Tensor Random(int64_t queries, int64_t refs, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  // A noisy diagonal, so that the searches have something to find.
  return Matrix(queries, refs, [&](int64_t q, int64_t r) {
    return u(rng) + (std::abs(r - q * refs / queries) <= 1 ? -0.5f : 0.0f) + 0.5f;
  });
}

SequenceOptions Plain(int64_t ds, double vmin, double vmax, int64_t uniqueness_window) {
  SequenceOptions o;
  o.ds = ds;
  o.vmin = vmin;
  o.vmax = vmax;
  o.contrast_enhancement = false;  // hand-computable sums
  o.uniqueness_window = uniqueness_window;
  return o;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(SequenceOptions, DefaultsAreOpenSeqSlams) {
  const SequenceOptions o;
  EXPECT_EQ(o.ds, 10);
  EXPECT_EQ(o.vmin, 0.8);
  EXPECT_EQ(o.vmax, 1.2);
  EXPECT_TRUE(o.contrast_enhancement);
  EXPECT_EQ(o.contrast_window, 10);
  EXPECT_EQ(o.uniqueness_window, 10);
  EXPECT_EQ(o.placement, SequencePlacement::kOriginal);
  EXPECT_NO_THROW(o.Check());
}

TEST(SequenceOptions, CheckNamesTheField) {
  const auto check = [](const std::function<void(SequenceOptions&)>& change) {
    SequenceOptions o;
    change(o);
    return ErrorOf([&] { o.Check(); });
  };
  EXPECT_THAT(check([](auto& o) { o.ds = 1; }), HasSubstr("SequenceOptions::ds must be >= 2"));
  EXPECT_THAT(check([](auto& o) { o.vmin = 1.3; }),
              HasSubstr("SequenceOptions::vmin (1.3) must be <= SequenceOptions::vmax (1.2)"));
  EXPECT_THAT(check([](auto& o) { o.vmin = -0.1; }), HasSubstr("SequenceOptions::vmin"));
  EXPECT_THAT(check([](auto& o) { o.vmax = NAN; }), HasSubstr("SequenceOptions::vmax"));
  EXPECT_THAT(check([](auto& o) { o.contrast_window = 5; }),
              HasSubstr("SequenceOptions::contrast_window must be even"));
  EXPECT_THAT(check([](auto& o) { o.uniqueness_window = 3; }),
              HasSubstr("SequenceOptions::uniqueness_window must be even"));
  EXPECT_THAT(check([](auto& o) { o.num_threads = -1; }),
              HasSubstr("SequenceOptions::num_threads"));
  // Without contrast enhancement its window is not used.
  EXPECT_EQ(check([](auto& o) {
              o.contrast_enhancement = false;
              o.contrast_window = 3;
            }),
            "(no error)");
}

TEST(SequencePlacement, StringsRoundTrip) {
  for (const auto p : {SequencePlacement::kOriginal, SequencePlacement::kCausal}) {
    EXPECT_EQ(SequencePlacementFromString(ToString(p)), p);
  }
  EXPECT_THAT(ErrorOf([] { SequencePlacementFromString("centred"); }),
              HasSubstr("SequenceOptions::placement must be original or causal, got 'centred'"));
  EXPECT_STREQ(ToString(SequenceStatus::kNoSequence), "no_sequence");
}

TEST(SequenceOptionsFromJson, KeysOverTheBaseAndErrorsNamingThem) {
  SequenceOptions base;
  base.placement = SequencePlacement::kCausal;
  base.ds = 4;
  const SequenceOptions o = SequenceOptionsFromJson(
      {{"vmax", 1.5}, {"num_threads", 2}, {"contrast_enhancement", false}}, "sequence", base);
  EXPECT_EQ(o.placement, SequencePlacement::kCausal);  // the base's, not the default
  EXPECT_EQ(o.ds, 4);
  EXPECT_EQ(o.vmax, 1.5);
  EXPECT_EQ(o.num_threads, 2);
  EXPECT_FALSE(o.contrast_enhancement);
  EXPECT_EQ(SequenceOptionsFromJson(nlohmann::json::object(), "x").placement,
            SequencePlacement::kOriginal);
  EXPECT_THAT(ErrorOf([] {
                SequenceOptionsFromJson({{"length", 3}}, "sequence");
              }),
              HasSubstr("sequence: unknown key 'length' (ds, vmin, vmax"));
  EXPECT_THAT(ErrorOf([] {
                SequenceOptionsFromJson({{"ds", "six"}}, "sequence");
              }),
              HasSubstr("sequence: key 'ds' has the wrong type"));
  EXPECT_THAT(ErrorOf([] {
                SequenceOptionsFromJson({{"placement", "centred"}}, "sequence");
              }),
              HasSubstr("sequence: key 'placement': SequenceOptions::placement"));
  EXPECT_THAT(ErrorOf([] {
                SequenceOptionsFromJson({{"ds", 1}}, "sequence");
              }),
              HasSubstr("sequence: SequenceOptions::ds"));
}

// One row of 4 references, R = 2 (rows r - 1 .. r + 1, clipped), worked by hand:
// r = 0: {1, 2}: mean 1.5, std sqrt(0.5) -> -1/sqrt(2); r = 1: {1, 2, 4}: mean 7/3,
// std sqrt(7/3) -> -1/sqrt(21); r = 2: {2, 4, 8}: -(2/3)/sqrt(28/3) = -1/sqrt(21);
// r = 3: {4, 8}: mean 6, std sqrt(8) -> 1/sqrt(2).
TEST(EnhanceContrast, HandExample) {
  const Tensor dd = EnhanceContrast(Tensor({1, 4}, {1, 2, 4, 8}), 2);
  EXPECT_NEAR(dd.data()[0], -1 / std::sqrt(2.0), 1e-6);
  EXPECT_NEAR(dd.data()[1], -1 / std::sqrt(21.0), 1e-6);
  EXPECT_NEAR(dd.data()[2], -1 / std::sqrt(21.0), 1e-6);
  EXPECT_NEAR(dd.data()[3], 1 / std::sqrt(2.0), 1e-6);
}

// A window of equal distances has std 0: 0 / 0 = NaN, as in the original. {5, 5, 1} at r = 2:
// mean 11/3, std sqrt(16/3) -> (4/3) / sqrt(16/3) = 1/sqrt(3); {5, 1}: -1/sqrt(2).
TEST(EnhanceContrast, FlatWindowIsNaNAndWindowsAreClippedNotShifted) {
  const Tensor dd = EnhanceContrast(Tensor({1, 4}, {5, 5, 5, 1}), 2);
  EXPECT_TRUE(std::isnan(dd.data()[0]));
  EXPECT_TRUE(std::isnan(dd.data()[1]));
  EXPECT_NEAR(dd.data()[2], 1 / std::sqrt(3.0), 1e-6);
  EXPECT_NEAR(dd.data()[3], -1 / std::sqrt(2.0), 1e-6);
  // Columns (queries) are independent: the window runs over references only.
  const Tensor two = EnhanceContrast(Tensor({2, 4}, {1, 2, 4, 8, 5, 5, 5, 1}), 2);
  EXPECT_NEAR(two.data()[1], -1 / std::sqrt(21.0), 1e-6);
  EXPECT_TRUE(std::isnan(two.data()[4]));
}

// 6 x 6, D = |q - r| + 1 (one clean diagonal), ds = 2 (queries q - 1 .. q + 1), v = 1 only.
// Query 1, start s covers references s, s + 1, s + 2: s = 0 sums 1 + 1 + 1 = 3, s = 1: 6,
// s = 2: 9, s = 3: 12, s >= 4 runs past reference 5: inf. Best start 0 -> reference 0 + ds/2 = 1.
// Window [0, 1]; the best outside is 9: uniqueness 3 / 9.
TEST(MatchSequences, CleanDiagonal) {
  const Tensor d = Matrix(6, 6, [](int64_t q, int64_t r) { return std::abs(q - r) + 1.0f; });
  const auto m = MatchSequences(d, Plain(2, 1.0, 1.0, 2), 6);
  ASSERT_EQ(m.size(), 6u);
  // Only queries with a full sequence around them get a match.
  EXPECT_EQ(m[0].status, SequenceStatus::kNoSequence);
  EXPECT_EQ(m[5].status, SequenceStatus::kNoSequence);
  for (int q = 1; q <= 4; ++q) {
    ASSERT_TRUE(m[q].matched()) << q;
    EXPECT_EQ(m[q].reference, q);
    EXPECT_EQ(m[q].score, 3);
    EXPECT_EQ(m[q].velocity, 1.0);
  }
  EXPECT_DOUBLE_EQ(m[1].uniqueness, 3.0 / 9.0);
  // Reference r is scored by start r - 1: reference 0 is never reachable (inf), as is 5 (start 4
  // runs past the end). Order: score, then reference.
  EXPECT_EQ(m[1].top, (std::vector<int64_t>{1, 2, 3, 4, 0, 5}));
  EXPECT_EQ(m[1].top_scores[1], 6);
  EXPECT_TRUE(std::isinf(m[1].top_scores[4]));
  // Query 4 (queries 3..5): start 3 sums 3; outside the window [2, 4] the best is start 1
  // (3 + 3 + 3 = 9; starts 5 and 6 are inf): 3 / 9 again.
  EXPECT_DOUBLE_EQ(m[4].uniqueness, 3.0 / 9.0);
}

// Velocities other than 1: query q sits at reference q / 2 + 1 (rounded down), so the true
// trajectory moves half a reference per query. ds = 4, vmin 0.5, vmax 1: moves 2, 3, 4, i.e.
// v = 0.5, 0.75, 1 with offsets floor(t v) = {0,0,1,1,2}, {0,0,1,2,3}, {0,1,2,3,4}.
// D = 1 on the true path, 2 elsewhere. Query 2 (queries 0..4 at references 1,1,2,2,3): start 1
// with v = 0.5 hits all five: score 5. The reported reference is start + ds/2 = 3, not the
// trajectory's position at query 2 (reference 2): the original's quirk, whatever velocity won.
TEST(MatchSequences, SlowTrajectoryReportsStartPlusHalf) {
  const Tensor d = Matrix(7, 8, [](int64_t q, int64_t r) { return r == q / 2 + 1 ? 1.0f : 2.0f; });
  const auto m = MatchSequences(d, Plain(4, 0.5, 1.0, 2), 8);
  ASSERT_TRUE(m[2].matched());
  EXPECT_EQ(m[2].reference, 3);
  EXPECT_EQ(m[2].score, 5);
  EXPECT_EQ(m[2].velocity, 0.5);
  // Starts >= 3 miss every cell (10); the window is starts 0..3 -> the best outside is 10.
  EXPECT_DOUBLE_EQ(m[2].uniqueness, 0.5);
  // The other queries (their true path, offsets {0,1,1,2,2}, is none of the velocities) against
  // the line-by-line translation of the MATLAB code.
  const auto naive = testing::NaiveOriginal(d, {4, 0.5, 1.0, false, 10, 2});
  for (int q = 0; q < 7; ++q) {
    ASSERT_EQ(m[q].matched(), naive[q].matched) << q;
    if (!m[q].matched()) continue;
    EXPECT_EQ(m[q].reference, naive[q].reference) << q;
    EXPECT_EQ(m[q].score, naive[q].score) << q;
    EXPECT_DOUBLE_EQ(m[q].uniqueness, naive[q].ratio) << q;
  }
}

// The velocities are move / ds for steps of 1 in move from vmin * ds (the original's vskip is never
// read), and moves need not be integers: vmin 0.85, vmax 1.1, ds 4 give moves 3.4 and 4.4, so
// v = 0.85 (offsets floor(t v) = {0,0,1,2,3}) and v = 1.1 ({0,1,2,3,4}, the diagonal).
TEST(MatchSequences, VelocityStepIsOneReferencePerSequence) {
  const Tensor d = Matrix(9, 9, [](int64_t q, int64_t r) { return r == q ? 1.0f : 2.0f; });
  const auto m = MatchSequences(d, Plain(4, 0.85, 1.1, 2), 9);
  ASSERT_TRUE(m[4].matched());
  EXPECT_EQ(m[4].reference, 4);
  EXPECT_EQ(m[4].score, 5);
  EXPECT_DOUBLE_EQ(m[4].velocity, 4.4 / 4);
}

// Ties: equal scores go to the lowest start (MATLAB's min), equal velocities to the lowest.
TEST(MatchSequences, TiesGoToTheLowestIndex) {
  // Every cell 1: every trajectory inside the references sums to ds + 1.
  const Tensor d = Matrix(5, 10, [](int64_t, int64_t) { return 1.0f; });
  const auto m = MatchSequences(d, Plain(2, 0.5, 1.5, 2), 10);
  ASSERT_TRUE(m[2].matched());
  EXPECT_EQ(m[2].reference, 0 + 1);  // start 0 + ds/2
  EXPECT_EQ(m[2].score, 3);
  EXPECT_EQ(m[2].velocity, 0.5);
  // The best outside the window is as good: uniqueness 1.
  EXPECT_EQ(m[2].uniqueness, 1.0);
}

// Near the edges of the references: with vmin < 0.5 the best start's + ds/2 can lie past the last
// reference (the original would return an index outside the database); that query gets no match.
TEST(MatchSequences, EdgesOfTheReferences) {
  // Queries at the very end of the references, not moving (v = 0 fits).
  const Tensor d = Matrix(5, 6, [](int64_t, int64_t r) { return r == 5 ? 1.0f : 2.0f; });
  const auto m = MatchSequences(d, Plain(2, 0.0, 1.0, 2), 6);
  EXPECT_EQ(m[2].status, SequenceStatus::kOutsideReferences);
  // Causal: indexed by the last reference, reported there.
  SequenceOptions causal = Plain(2, 0.0, 1.0, 2);
  causal.placement = SequencePlacement::kCausal;
  const auto c = MatchSequences(d, causal, 6);
  ASSERT_TRUE(c[2].matched());
  EXPECT_EQ(c[2].reference, 5);
  EXPECT_EQ(c[2].velocity, 0.0);
  EXPECT_EQ(c[1].status, SequenceStatus::kNoSequence);  // only frames >= ds have a past sequence
}

// Too few references for the uniqueness window: the original fails (min of an empty set).
TEST(MatchSequences, WindowCoveringEveryStartIsNoMatch) {
  const Tensor d = Matrix(3, 2, [](int64_t q, int64_t r) { return q == r ? 1.0f : 2.0f; });
  // v = 0: starts 0, 1 (and the inf start 2) all lie in the window around the best.
  const auto m = MatchSequences(d, Plain(2, 0.0, 0.0, 10), 2);
  EXPECT_EQ(m[1].status, SequenceStatus::kWindowCoversAll);
  // v = 1 needs 3 references: every trajectory runs past the end.
  EXPECT_EQ(MatchSequences(d, Plain(2, 1.0, 1.0, 10), 2)[1].status,
            SequenceStatus::kNoFiniteTrajectory);
}

// Causal vs original on the same matrix: the original's query q uses queries q - 1 .. q + 1 and
// reports start + 1; the causal query q + 1 uses the same queries and reports the trajectory's
// end, start + 2 on the diagonal: one frame later, the same reference offset, the same score.
TEST(MatchSequences, CausalAgainstOriginal) {
  const Tensor d = Matrix(6, 6, [](int64_t q, int64_t r) { return std::abs(q - r) + 1.0f; });
  SequenceOptions o = Plain(2, 1.0, 1.0, 2);
  const auto original = MatchSequences(d, o, 6);
  o.placement = SequencePlacement::kCausal;
  const auto causal = MatchSequences(d, o, 6);
  EXPECT_EQ(causal[0].status, SequenceStatus::kNoSequence);
  EXPECT_EQ(causal[1].status, SequenceStatus::kNoSequence);
  for (int q = 2; q < 6; ++q) {
    ASSERT_TRUE(causal[q].matched()) << q;
    EXPECT_EQ(causal[q].reference, q);
    EXPECT_EQ(causal[q].score, original[q - 1].score);
  }
  // Query 2: ends e = 2 (3), 3 and 1 (6), 4 and 0... e = 0 and 1 would start before reference 0
  // (inf); e = 4: 9, e = 5: 12. Window [1, 3]: best outside 9 -> 1/3.
  EXPECT_DOUBLE_EQ(causal[2].uniqueness, 3.0 / 9.0);
  EXPECT_TRUE(std::isinf(causal[2].top_scores.back()));
}

TEST(MatchSequences, EqualsTheNaiveTranslationOnRandomMatrices) {
  struct Case {
    int64_t queries, refs, ds;
    double vmin, vmax;
    bool contrast;
    int64_t R, Rwindow;
  };
  for (const Case& c :
       {Case{30, 40, 10, 0.8, 1.2, true, 10, 10},
        Case{25, 20, 5, 0.7, 1.45, true, 4, 6},  // odd ds, fractional moves
        Case{12, 50, 4, 0.0, 2.0, false, 10, 0}, Case{40, 15, 6, 0.3, 1.0, true, 2, 4}}) {
    const Tensor d = Random(c.queries, c.refs, static_cast<uint32_t>(c.queries * 31 + c.refs));
    const testing::NaiveParams p{c.ds, c.vmin, c.vmax, c.contrast, c.R, c.Rwindow};
    SequenceOptions o;
    o.ds = c.ds;
    o.vmin = c.vmin;
    o.vmax = c.vmax;
    o.contrast_enhancement = c.contrast;
    o.contrast_window = c.R;
    o.uniqueness_window = c.Rwindow;
    for (const auto placement : {SequencePlacement::kOriginal, SequencePlacement::kCausal}) {
      o.placement = placement;
      const auto ours = MatchSequences(d, o, 5);
      const auto naive = placement == SequencePlacement::kOriginal ? testing::NaiveOriginal(d, p)
                                                                   : testing::NaiveCausal(d, p);
      int matched = 0;
      for (int64_t q = 0; q < c.queries; ++q) {
        SCOPED_TRACE(::testing::Message() << ToString(placement) << " ds " << c.ds << " q " << q);
        ASSERT_EQ(ours[q].matched(), naive[q].matched);
        if (!naive[q].matched) continue;
        ++matched;
        EXPECT_EQ(ours[q].reference, naive[q].reference);
        EXPECT_NEAR(ours[q].score, naive[q].score, 1e-9 * (1 + naive[q].score));
        EXPECT_NEAR(ours[q].uniqueness, naive[q].ratio, 1e-9);
        EXPECT_EQ(ours[q].top.at(0), ours[q].reference);
      }
      EXPECT_GT(matched, 0);
    }
  }
}

// The original MATLAB code itself (doContrastEnhancement.m and doFindMatches.m of
// OpenSLAM-org/openslam_openseqslam, run once in GNU Octave 7.3 on this matrix; tests/sequence/
// openseqslam_reference.m is the script): matched reference (made 0-based) and ratio per query.
Tensor OctaveCaseMatrix() {
  return Matrix(30, 26, [](int64_t q, int64_t r) {
    const double h = static_cast<double>((q * 7919 + r * 104729 + q * r * 31) % 1009);
    return static_cast<float>(h / 1009 + 1 - (r == 4 * q / 5 + 2 ? 0.8 : 0.0));
  });
}

void ExpectOctave(const SequenceOptions& o, int64_t first, const std::vector<int64_t>& refs,
                  const std::vector<double>& ratios) {
  const auto m = MatchSequences(OctaveCaseMatrix(), o);
  for (int64_t q = 0; q < 30; ++q) {
    SCOPED_TRACE(q);
    const int64_t i = q - first;
    if (i < 0 || i >= static_cast<int64_t>(refs.size())) {
      EXPECT_FALSE(m[q].matched());  // NaN in the original
      continue;
    }
    ASSERT_TRUE(m[q].matched());
    EXPECT_EQ(m[q].reference, refs[i]);
    // The original works in single precision.
    EXPECT_NEAR(m[q].uniqueness, ratios[i], 2e-6);
  }
}

TEST(MatchSequences, EqualsTheOriginalMatlabCodeDefaults) {
  ExpectOctave(
      SequenceOptions{}, 5,
      {7, 8, 8, 9, 10, 11, 12, 12, 13, 14, 15, 16, 16, 17, 18, 19, 19, 20, 21, 22},
      {0.3923237168116227,  0.68346606581778613, 0.6922979212567304,  0.59586689760868849,
       0.62014103549864541, 0.39281760810945265, 0.64234686667745544, 0.68518998187010938,
       0.57643134924775663, 0.46155607956322381, 0.372082311822925,   0.64552997519449029,
       0.59808841002479163, 0.58351020481343874, 0.59177202085770475, 0.35985278298443402,
       0.60358360124944943, 0.67915192272391056, 0.6083298335839179,  0.61655216370617849});
}

// ds = 5 (rounded up to 6), vmin 0.5, vmax 1.5, R = 4, Rwindow = 4. Query 14's match (3) is far
// from the others: a weak, non-unique match (ratio 0.96), exactly as the original finds it.
TEST(MatchSequences, EqualsTheOriginalMatlabCodeOddDs) {
  SequenceOptions o;
  o.ds = 5;
  o.vmin = 0.5;
  o.vmax = 1.5;
  o.contrast_window = 4;
  o.uniqueness_window = 4;
  ExpectOctave(
      o, 3,
      {5, 5, 7, 7, 7, 9, 9, 11, 11, 12, 13, 3, 15, 15, 16, 17, 17, 19, 20, 20, 21, 22, 23, 23},
      {0.72035192150642047, 0.73773379768068281, 0.4455979337922143,  0.52669624312377028,
       0.52820856404755634, 0.48694184771869736, 0.5094408330175727,  0.35502154881320502,
       0.7186051898196657,  0.55911756680269686, 0.76527040823261205, 0.95551254124042406,
       0.51345049734776393, 0.96046116601612663, 0.59543550908848497, 0.55319836626784724,
       0.74694386420824843, 0.61244923381454552, 0.63566138617359069, 0.80208538982821398,
       0.63147601395970454, 0.712306144181302,   0.60888175907042519, 0.87408039762679768});
}

TEST(MatchSequences, ParallelEqualsSerial) {
  const Tensor d = Random(60, 70, 7);
  SequenceOptions o;
  o.num_threads = 1;
  const auto serial = MatchSequences(d, o);
  o.num_threads = 4;
  const auto parallel = MatchSequences(d, o);
  for (size_t q = 0; q < serial.size(); ++q) {
    EXPECT_EQ(serial[q].reference, parallel[q].reference);
    EXPECT_EQ(serial[q].score, parallel[q].score);
    EXPECT_EQ(serial[q].uniqueness, parallel[q].uniqueness);
  }
}

TEST(MatchSequences, BadInputNamesTheProblem) {
  const Tensor d = Random(6, 6, 1);
  EXPECT_THAT(ErrorOf([&] { MatchSequences(d, SequenceOptions{}); }),
              HasSubstr("SequenceOptions::ds = 10 is longer than the traverse: a sequence covers "
                        "ds + 1 = 11 query frames, the matrix has 6 queries"));
  SequenceOptions o;
  o.ds = 4;
  o.vmin = 2;
  EXPECT_THAT(ErrorOf([&] { MatchSequences(d, o); }),
              HasSubstr("SequenceOptions::vmin (2) must be <= SequenceOptions::vmax (1.2)"));
  Tensor nan = d;
  nan.data()[2 * 6 + 3] = NAN;
  o.vmin = 0.8;
  EXPECT_THAT(ErrorOf([&] { MatchSequences(nan, o); }),
              HasSubstr("MatchSequences: the distance of query 2 to reference 3 is not finite"));
  nan.data()[2 * 6 + 3] = INFINITY;
  EXPECT_THAT(ErrorOf([&] { MatchSequences(nan, o); }), HasSubstr("query 2 to reference 3"));
  EXPECT_THAT(ErrorOf([&] { MatchSequences(Tensor({6}), o); }), HasSubstr("queries x references"));
  EXPECT_THAT(ErrorOf([&] {
                MatchSequences(Tensor({6, 1}), o);
              }),
              HasSubstr("at least 2 references"));
}

TEST(ToQueryMatches, MatchedQueriesOnlyInTheEvaluationsForm) {
  const Tensor d = Matrix(6, 6, [](int64_t q, int64_t r) { return std::abs(q - r) + 1.0f; });
  const auto m = MatchSequences(d, Plain(2, 1.0, 1.0, 2), 6);
  const std::vector<int64_t> evaluated = MatchedQueries(m, {0, 2, 3, 5});
  EXPECT_EQ(evaluated, (std::vector<int64_t>{2, 3}));
  const std::vector<QueryMatch> q = ToQueryMatches(m, evaluated);
  ASSERT_EQ(q.size(), 2u);
  EXPECT_EQ(q[0].query, 0);  // position in the evaluated list, as Evaluate wants
  EXPECT_EQ(q[0].best, 2);
  EXPECT_EQ(q[0].distance, 3.0f);
  EXPECT_DOUBLE_EQ(q[0].quality, m[2].uniqueness);
  EXPECT_EQ(q[1].top, m[3].top);
  EXPECT_THAT(ErrorOf([&] { ToQueryMatches(m, {0}); }),
              HasSubstr("query 0 has no sequence match (no_sequence)"));
}

}  // namespace
}  // namespace vprfilter
