#include "vprfilter/evaluation/place_matching.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;

// method.md section 6 written out literally (the O vector, then its maximum outside the window), to
// check the implementation's shortcut through the raw distances.
double LiteralQuality(const std::vector<float>& d, int64_t window) {
  const double max_d = *std::max_element(d.begin(), d.end());
  const double min_d = *std::min_element(d.begin(), d.end());
  const int64_t n = static_cast<int64_t>(d.size());
  if (max_d == min_d) return 1.0;
  const int64_t m = std::min_element(d.begin(), d.end()) - d.begin();
  std::vector<double> o(n);
  for (int64_t k = 0; k < n; ++k) {
    o[k] = (max_d - d[k]) / (max_d - min_d) - 0.001;
    if (o[k] < 0.1) o[k] = 0.001;
  }
  o[m] = 0.999;
  double o2 = -1;
  for (int64_t k = 0; k < n; ++k) {
    if (k < m - window || k > m + window) o2 = std::max(o2, o[k]);
  }
  if (o2 < 0) return 0.0;
  return std::log(o[m]) / std::log(o2);
}

// O2 for a second-best distance `second` (float, as stored) on a row with the given extremes.
double ExpectedQuality(float min_d, float max_d, float second) {
  double o2 = (double{max_d} - second) / (double{max_d} - min_d) - 0.001;
  if (o2 < 0.1) o2 = 0.001;
  return std::log(0.999) / std::log(o2);
}

QueryMatch MatchOne(const std::vector<float>& row, int64_t window, int64_t k = 20) {
  const auto matches = MatchPlaces(Tensor({1, static_cast<int64_t>(row.size())}, row), window, k);
  EXPECT_EQ(matches.size(), 1u);
  return matches.at(0);
}

TEST(MatchPlaces, BestTopAndQualityOutsideTheWindow) {
  const std::vector<float> row = {0.5f, 0.1f, 0.15f, 0.9f, 0.7f};
  const QueryMatch w0 = MatchOne(row, 0);
  EXPECT_EQ(w0.query, 0);
  EXPECT_EQ(w0.best, 1);
  EXPECT_FLOAT_EQ(w0.distance, 0.1f);
  EXPECT_THAT(w0.top, ElementsAre(1, 2, 0, 4, 3));
  // Window 0: the second best is reference 2 (0.15): O2 = 0.75/0.8 - 0.001.
  EXPECT_NEAR(w0.quality, ExpectedQuality(0.1f, 0.9f, 0.15f), 1e-12);
  // Window 1 hides references 0..2: the best outside is reference 4 (0.7).
  EXPECT_NEAR(MatchOne(row, 1).quality, ExpectedQuality(0.1f, 0.9f, 0.7f), 1e-12);
  EXPECT_NEAR(MatchOne(row, 2).quality, ExpectedQuality(0.1f, 0.9f, 0.7f), 1e-12);
}

TEST(MatchPlaces, LowNormalisedScoresBecomeEps) {
  // O2 = 0.05/0.8 - 0.001 < 0.1 -> eps, so quality = log(0.999) / log(0.001).
  const QueryMatch m = MatchOne({0.1f, 0.85f, 0.9f}, 0);
  EXPECT_NEAR(m.quality, std::log(0.999) / std::log(0.001), 1e-12);
}

TEST(MatchPlaces, TiesGoToTheLowestIndex) {
  const QueryMatch m = MatchOne({0.3f, 0.1f, 0.1f, 0.5f}, 0);
  EXPECT_EQ(m.best, 1);
  EXPECT_THAT(m.top, ElementsAre(1, 2, 0, 3));
  // The tied reference 2 lies outside window 0: O2 = 0.999 and quality 1.
  EXPECT_DOUBLE_EQ(m.quality, 1.0);
}

TEST(MatchPlaces, AllDistancesEqualGiveQualityOne) {
  const QueryMatch m = MatchOne({0.4f, 0.4f, 0.4f}, 0, 2);
  EXPECT_EQ(m.best, 0);
  EXPECT_THAT(m.top, ElementsAre(0, 1));
  EXPECT_DOUBLE_EQ(m.quality, 1.0);
}

TEST(MatchPlaces, WindowCoveringEveryReferenceGivesQualityZero) {
  EXPECT_DOUBLE_EQ(MatchOne({0.3f, 0.1f, 0.2f}, 1).quality, 0.0);
  EXPECT_DOUBLE_EQ(MatchOne({0.3f, 0.1f, 0.2f}, 100).quality, 0.0);
  EXPECT_GT(MatchOne({0.3f, 0.1f, 0.2f, 0.9f}, 1).quality, 0.0);
}

TEST(MatchPlaces, TopIsCutToTheReferenceCount) {
  EXPECT_THAT(MatchOne({0.2f, 0.1f}, 0, 20).top, ElementsAre(1, 0));
  EXPECT_TRUE(MatchOne({0.2f, 0.1f}, 0, 0).top.empty());
}

TEST(MatchPlaces, AgreesWithTheLiteralDefinitionOnRandomRows) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> uniform(0.0f, 2.0f);
  const int64_t queries = 40, refs = 37;
  std::vector<float> values(queries * refs);
  for (float& v : values) v = std::round(uniform(rng) * 20) / 20;  // coarse: many ties
  const Tensor distances({queries, refs}, values);
  for (const int64_t window : {0, 3, 10, 40}) {
    const auto matches = MatchPlaces(distances, window, 5);
    ASSERT_EQ(matches.size(), static_cast<size_t>(queries));
    for (int64_t q = 0; q < queries; ++q) {
      const std::vector<float> row(values.begin() + q * refs, values.begin() + (q + 1) * refs);
      EXPECT_EQ(matches[q].query, q);
      EXPECT_EQ(matches[q].best, std::min_element(row.begin(), row.end()) - row.begin());
      EXPECT_NEAR(matches[q].quality, LiteralQuality(row, window), 1e-12) << q << " " << window;
      ASSERT_EQ(matches[q].top.size(), 5u);
      for (size_t i = 1; i < 5; ++i) {
        const int64_t a = matches[q].top[i - 1], b = matches[q].top[i];
        EXPECT_TRUE(row[a] < row[b] || (row[a] == row[b] && a < b));
      }
    }
  }
}

TEST(MatchPlaces, Errors) {
  EXPECT_THROW(MatchPlaces(Tensor({3}, 0.0f), 0), Error);
  EXPECT_THROW(MatchPlaces(Tensor({2, 2}, 0.0f), -1), Error);
  EXPECT_THROW(MatchPlaces(Tensor({1, 0}), 0), Error);
  EXPECT_THROW(MatchPlaces(Tensor({1, 2}, std::vector<float>{0.1f, NAN}), 0), Error);
  EXPECT_TRUE(MatchPlaces(Tensor({0, 3}), 0).empty());
}

}  // namespace
}  // namespace vprfilter
