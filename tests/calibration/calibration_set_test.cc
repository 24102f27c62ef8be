#include "vprfilter/calibration/calibration_set.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>
#include <set>

#include "test_support.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;
using ::testing::ElementsAreArray;
using ::testing::HasSubstr;

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

int64_t Distance(int64_t a, int64_t b) { return a > b ? a - b : b - a; }

CalibrationSetOptions Nordland() {
  CalibrationSetOptions options;
  options.queries = Expand(ParseIndexRange("1470:5:1715", "--calib"));
  options.gt_tolerance = 10;
  return options;
}

TEST(UniformIndexTest, PowerOfTwoNeedsNoRejection) {
  std::mt19937_64 a(7), b(7);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(UniformIndex(a, 8), b() % 8);
}

TEST(UniformIndexTest, RejectsTheIncompleteLastCopy) {
  // n = 2^63 + 1: floor(2^64 / n) * n = n, so every x >= n is rejected and the result is x itself.
  const uint64_t n = (uint64_t{1} << 63) + 1;
  std::mt19937_64 a(3), b(3);
  for (int i = 0; i < 50; ++i) {
    const uint64_t got = UniformIndex(a, n);
    uint64_t x;
    do x = b();
    while (x >= n);
    EXPECT_EQ(got, x);
  }
}

TEST(UniformIndexTest, IsRoughlyUniform) {
  std::mt19937_64 rng(11);
  std::vector<int> counts(7, 0);
  for (int i = 0; i < 70000; ++i) ++counts[UniformIndex(rng, 7)];
  for (int c : counts) EXPECT_NEAR(c, 10000, 500);
}

TEST(SampleTest, PartialFisherYatesDrawsDistinctElementsInDrawOrder) {
  std::mt19937_64 a(5), b(5);
  const auto drawn = SampleWithoutReplacement({10, 20, 30, 40, 50}, 3, a);
  // The documented procedure, by hand.
  std::vector<int64_t> c = {10, 20, 30, 40, 50}, expected;
  for (uint64_t t = 0; t < 3; ++t) {
    std::swap(c[t], c[t + UniformIndex(b, 5 - t)]);
    expected.push_back(c[t]);
  }
  EXPECT_EQ(drawn, expected);
  EXPECT_EQ(std::set<int64_t>(drawn.begin(), drawn.end()).size(), 3u);
}

TEST(CalibrationSetTest, NordlandProtocolShape) {
  const auto sets = BuildCalibrationSets(Nordland(), 4000, 4000);
  ASSERT_EQ(sets.size(), 50u);
  for (const CalibrationSet& s : sets) {
    EXPECT_EQ(s.reference, s.query);
    ASSERT_EQ(s.negatives.size(), 5u);
    EXPECT_EQ(s.negatives[0], s.reference + 50);
    std::set<int64_t> distinct(s.negatives.begin(), s.negatives.end());
    EXPECT_EQ(distinct.size(), 5u);
    for (int64_t n : s.negatives) {
      EXPECT_GE(Distance(n, s.reference), 50);  // the hard one is exactly 50 away
      EXPECT_GT(Distance(n, s.reference), 10);  // so none is within the tolerance
      EXPECT_GE(n, 0);
      EXPECT_LT(n, 4000);
    }
    for (size_t k = 1; k < 5; ++k) EXPECT_GT(Distance(s.negatives[k], s.reference), 50);
  }
}

TEST(CalibrationSetTest, SameSeedSameSetsOtherSeedOtherSets) {
  CalibrationSetOptions options = Nordland();
  const auto a = BuildCalibrationSets(options, 4000, 4000);
  const auto b = BuildCalibrationSets(options, 4000, 4000);
  options.seed = 2;
  const auto c = BuildCalibrationSets(options, 4000, 4000);
  bool any_difference = false;
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].negatives, b[i].negatives);
    if (a[i].negatives != c[i].negatives) any_difference = true;
    EXPECT_EQ(a[i].negatives[0], c[i].negatives[0]);  // the hard negative is not random
  }
  EXPECT_TRUE(any_difference);
}

// Pins the draws for one small configuration: a change of the RNG mapping (or of the candidate
// order) would silently change every calibration, so it must show up here. The values were
// computed by an independent implementation (Python, mt19937_64 written out) of
// docs/calibration_sets.md.
TEST(CalibrationSetTest, GoldenSets) {
  CalibrationSetOptions options;
  options.queries = {0, 10, 25, 39};
  options.hard_offset = 5;
  options.random_negatives = 3;
  options.seed = 42;
  const auto sets = BuildCalibrationSets(options, 40, 40);
  ASSERT_EQ(sets.size(), 4u);
  EXPECT_THAT(sets[0].negatives, ElementsAreArray<int64_t>({5, 30, 18, 7}));
  EXPECT_THAT(sets[1].negatives, ElementsAreArray<int64_t>({15, 22, 25, 18}));
  EXPECT_THAT(sets[2].negatives, ElementsAreArray<int64_t>({30, 35, 1, 3}));
  EXPECT_THAT(sets[3].negatives, ElementsAreArray<int64_t>({34, 25, 17, 8}));
}

TEST(CalibrationSetTest, HardNegativeGoesBackwardsAtTheEnd) {
  CalibrationSetOptions options;
  options.queries = {190, 149, 150};
  options.hard_offset = 50;
  options.random_negatives = 2;
  const auto sets = BuildCalibrationSets(options, 200, 200);
  EXPECT_EQ(sets[0].negatives[0], 140);  // 190 + 50 is past the end
  EXPECT_EQ(sets[1].negatives[0], 199);  // 149 + 50 = 199 is the last frame
  EXPECT_EQ(sets[2].negatives[0], 100);  // 150 + 50 = 200 is past the end
  for (int64_t n : sets[2].negatives) EXPECT_LE(n, 100);
}

TEST(CalibrationSetTest, NegativeRangeLimitsTheRandomNegatives) {
  CalibrationSetOptions options = Nordland();
  options.negative_range = ParseIndexRange("3000:3999", "--neg-range");
  for (const CalibrationSet& s : BuildCalibrationSets(options, 4000, 4000)) {
    EXPECT_EQ(s.negatives[0], s.reference + 50);  // the hard negative ignores the range
    for (size_t k = 1; k < s.negatives.size(); ++k) {
      EXPECT_GE(s.negatives[k], 3000);
      EXPECT_LE(s.negatives[k], 3999);
    }
  }
}

TEST(CalibrationSetTest, ExactlyEnoughCandidatesUsesThemAll) {
  // References 0..20, d = 10, offset 5: candidates 0..4 and 16..20 minus the hard negative 15
  // (which is not > 5 away anyway): 10 frames.
  CalibrationSetOptions options;
  options.queries = {10};
  options.hard_offset = 5;
  options.random_negatives = 10;
  const auto sets = BuildCalibrationSets(options, 21, 21);
  std::set<int64_t> drawn(sets[0].negatives.begin() + 1, sets[0].negatives.end());
  EXPECT_THAT(drawn, ElementsAre(0, 1, 2, 3, 4, 16, 17, 18, 19, 20));
  options.random_negatives = 11;
  EXPECT_THAT(ErrorOf([&] { BuildCalibrationSets(options, 21, 21); }),
              HasSubstr("too few candidates"));
}

TEST(CalibrationSetTest, PairsGiveTheReference) {
  CalibrationSetOptions options;
  options.queries = {3, 7};
  options.references = std::map<int64_t, int64_t>{{3, 120}, {7, 200}};
  options.hard_offset = 20;
  const auto sets = BuildCalibrationSets(options, 10, 300);
  EXPECT_EQ(sets[0].reference, 120);
  EXPECT_EQ(sets[0].negatives[0], 140);
  EXPECT_EQ(sets[1].reference, 200);
  EXPECT_EQ(sets[1].negatives[0], 220);
  options.queries = {3, 5};
  EXPECT_THAT(ErrorOf([&] { BuildCalibrationSets(options, 10, 300); }),
              HasSubstr("no reference given for calibration query 5"));
  options.queries = {3};
  EXPECT_THAT(ErrorOf([&] { BuildCalibrationSets(options, 10, 100); }),
              HasSubstr("reference index 120 is out of range"));
}

TEST(CalibrationSetTest, BadInputGivesClearErrors) {
  CalibrationSetOptions options = Nordland();
  EXPECT_THAT(ErrorOf([&] { BuildCalibrationSets(options, 1700, 4000); }),
              HasSubstr("query index 1700 is out of range (the query folder has 1700 images"));
  EXPECT_THAT(ErrorOf([&] { BuildCalibrationSets(options, 4000, 1600); }),
              HasSubstr("no frame-aligned reference"));
  options.hard_offset = 10;
  EXPECT_THAT(ErrorOf([&] { BuildCalibrationSets(options, 4000, 4000); }),
              HasSubstr("CalibrationSetOptions::hard_offset 10 must be larger than "
                        "CalibrationSetOptions::gt_tolerance 10"));
  options = Nordland();
  options.negative_range = IndexRange{0, 1, 4000};
  EXPECT_THAT(ErrorOf([&] { BuildCalibrationSets(options, 4000, 4000); }),
              HasSubstr("CalibrationSetOptions::negative_range reaches frame 4000"));
  // Folders too short: 60 references, offset 50, reference 30: neither 80 nor -20 exists.
  CalibrationSetOptions short_folders;
  short_folders.queries = {30};
  EXPECT_THAT(ErrorOf([&] { BuildCalibrationSets(short_folders, 60, 60); }),
              HasSubstr("folders too short"));
  short_folders.queries = {};
  EXPECT_THAT(ErrorOf([&] { BuildCalibrationSets(short_folders, 60, 60); }),
              HasSubstr("CalibrationSetOptions::queries"));
  EXPECT_THAT(ErrorOf([&] { BuildCalibrationSets(Nordland(), 0, 4000); }),
              HasSubstr("query folder has no images"));
}

class CsvTest : public ::testing::Test {
 protected:
  std::string Write(const std::string& text) {
    const std::string path = (dir_ / "file.csv").string();
    std::ofstream(path) << text;
    return path;
  }
  testing::TempDir dir_;
};

TEST_F(CsvTest, ReadsPairs) {
  const auto pairs = ReadPairsCsv(Write("query,reference\n0,5\r\n 3 , 9\n\n7,7\n"));
  EXPECT_EQ(pairs, (std::map<int64_t, int64_t>{{0, 5}, {3, 9}, {7, 7}}));
}

TEST_F(CsvTest, BadPairsNameFileAndLine) {
  std::string path = Write("q,r\n0,5\n");
  EXPECT_THAT(ErrorOf([&] { ReadPairsCsv(path); }),
              HasSubstr(path + " line 1: expected the header \"query,reference\""));
  path = Write("query,reference\n0,5\n1,x\n");
  EXPECT_THAT(ErrorOf([&] { ReadPairsCsv(path); }), HasSubstr(path + " line 3"));
  path = Write("query,reference\n0,5\n0,6\n");
  EXPECT_THAT(ErrorOf([&] { ReadPairsCsv(path); }), HasSubstr("line 3: query 0 already has"));
  path = Write("query,reference\n0,5,6\n");
  EXPECT_THAT(ErrorOf([&] { ReadPairsCsv(path); }), HasSubstr("line 2: expected 2 fields"));
  EXPECT_THAT(ErrorOf([&] { ReadPairsCsv((dir_ / "missing.csv").string()); }),
              HasSubstr("cannot open pairs file"));
}

TEST_F(CsvTest, ReadsSets) {
  const auto sets = ReadSetsCsv(Write("1,2,60,70\n3,4,80,90\n"), 10, 100, 10);
  ASSERT_EQ(sets.size(), 2u);
  EXPECT_EQ(sets[1].query, 3);
  EXPECT_EQ(sets[1].reference, 4);
  EXPECT_THAT(sets[1].negatives, ElementsAre(80, 90));
}

TEST_F(CsvTest, BadSetsNameFileAndLine) {
  const auto error = [&](const std::string& text, std::optional<int64_t> tolerance = {}) {
    const std::string path = Write(text);
    const std::string message = ErrorOf([&] { ReadSetsCsv(path, 10, 100, tolerance); });
    EXPECT_THAT(message, HasSubstr(path));
    return message;
  };
  EXPECT_THAT(error(""), HasSubstr("is empty"));
  EXPECT_THAT(error("1,2\n"), HasSubstr("line 1: expected query,reference and at least one"));
  EXPECT_THAT(error("1,2,50,60\n1,2,50\n"), HasSubstr("line 2: has 3 fields, line 1 has 4"));
  EXPECT_THAT(error("10,2,50\n"), HasSubstr("line 1: query index 10 is out of range"));
  EXPECT_THAT(error("1,2,50\n1,100,50\n"),
              HasSubstr("line 2: reference index 100 is out of range"));
  EXPECT_THAT(error("1,2,500\n"), HasSubstr("reference index 500 is out of range"));
  EXPECT_THAT(error("1,2,2\n"), HasSubstr("is the reference itself"));
  EXPECT_THAT(error("1,2,50,50\n"), HasSubstr("listed twice"));
  EXPECT_THAT(error("1,2,-3\n"), HasSubstr("non-negative integer"));
  EXPECT_THAT(error("1,20,25\n", 10), HasSubstr("within ReadSetsCsv(gt_tolerance) 10"));
}

}  // namespace
}  // namespace vprfilter
