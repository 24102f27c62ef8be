// The matching and evaluation step shared by `match`, the experiment and Python: equal to the
// full-matrix path (MatchPlaces over CosineDistances, then Evaluate), and the pipeline's option
// checks.

#include "vprfilter/facade/match_pipeline.h"

#include <gtest/gtest.h>

#include <random>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/matching/cosine_distance.h"

namespace vprfilter {
namespace {

TEST(MatchAndEvaluateTest, EqualsTheFullMatrixPath) {
  const int64_t nr = 120, nq = 90, d = 32;
  const Tensor references = testing::RandomMatrix(nr, d, 1);
  Tensor queries = testing::RandomMatrix(nq, d, 2);
  // Queries near their own reference for most frames, so that the metrics are not trivial.
  for (int64_t q = 0; q < nq; ++q) {
    for (int64_t k = 0; k < d; ++k) {
      queries.data()[q * d + k] = 0.3f * queries.data()[q * d + k] + references.data()[q * d + k];
    }
  }
  const GroundTruth truth = GroundTruth::FromFrameTolerance(nr, nq, 2);
  PlaceDatabase database(d);
  database.Add(references);
  TopMatchOptions options;
  options.k = 20;
  options.window = 2;
  options.keep_distances = true;
  const EvaluatedMatches got = MatchAndEvaluate(database, queries, options, &truth);
  const Tensor distances = CosineDistances(queries, references);
  const std::vector<QueryMatch> expected = MatchPlaces(distances, 2, 20);
  ASSERT_TRUE(got.evaluation.has_value());
  EXPECT_EQ(MetricsToJson(*got.evaluation), MetricsToJson(Evaluate(expected, truth)));
  ASSERT_EQ(got.matches.distances.values().size(), distances.values().size());
  for (int64_t q = 0; q < nq; ++q) {
    EXPECT_EQ(got.matches.matches[q].best, expected[q].best);
    EXPECT_EQ(got.matches.matches[q].top, expected[q].top);
    EXPECT_EQ(got.matches.matches[q].quality, expected[q].quality);
  }
  // Without a ground truth: matches only.
  EXPECT_FALSE(MatchAndEvaluate(database, queries, options, nullptr).evaluation.has_value());
}

TEST(MatchAndEvaluateTest, WarnsAboutZeroNormDescriptors) {
  PlaceDatabase database(4);
  database.Add(testing::RandomMatrix(5, 4, 3));
  const Tensor queries({2, 4});  // zeros
  std::vector<std::string> warnings;
  MatchAndEvaluate(database, queries, TopMatchOptions{}, nullptr,
                   [&](const std::string& m) { warnings.push_back(m); });
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("2 zero-norm"), std::string::npos) << warnings[0];
}

TEST(MatchPipelineOptionsTest, ChecksNameTheFields) {
  MatchPipelineOptions o;
  const auto message = [&] {
    try {
      o.Check();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(message().find("MatchPipelineOptions::reference_dir"), std::string::npos);
  o.reference_dir = "r";
  o.query_dir = "q";
  o.out_dir = "o";
  o.describer.model.model = "m.onnx";
  o.describer.layer = "l";
  EXPECT_EQ(message(), "");
  o.k = 0;
  EXPECT_NE(message().find("MatchPipelineOptions::k must be >= 1"), std::string::npos);
  o.k = 20;
  o.report = true;
  EXPECT_NE(message().find("MatchPipelineOptions::report needs a ground truth"), std::string::npos);
  o.ground_truth.kind = GroundTruthKind::kFrameTolerance;
  o.ground_truth.tolerance = -1;
  EXPECT_NE(message().find("GroundTruthSource::tolerance"), std::string::npos);
  o.ground_truth.tolerance = 2;
  o.queries = "5:1";
  EXPECT_NE(message().find("MatchPipelineOptions::queries"), std::string::npos);
  EXPECT_EQ(DefaultQualityWindow(o.ground_truth), 2);
  EXPECT_EQ(GroundTruthKindFromString(GroundTruthKindName(GroundTruthKind::kGps)),
            GroundTruthKind::kGps);
}

}  // namespace
}  // namespace vprfilter
