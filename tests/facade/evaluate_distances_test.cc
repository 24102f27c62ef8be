// EvaluateFiles / EvaluateDistanceMatrix: the one evaluation of `vprfilter evaluate` and
// vprfilter.evaluate equals matching and evaluating by hand, reads every input the same way, and
// names the option fields in its errors.

#include "vprfilter/facade/evaluate_distances.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>

#include "test_support.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/evaluation/evaluation_outputs.h"
#include "vprfilter/matching/distance.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;
using testing::ErrorMessageOf;
using ::testing::HasSubstr;
using testing::RandomMatrix;
using testing::TempDir;

GroundTruthSource Tolerance(int64_t frames) {
  GroundTruthSource source;
  source.kind = GroundTruthKind::kFrameTolerance;
  source.tolerance = frames;
  return source;
}

// Queries near their own reference frame, so the metrics are not trivial.
Tensor NearQueries(const Tensor& references, uint64_t seed) {
  Tensor queries = RandomMatrix(references.dim(0) - 2, references.dim(1), seed);
  for (int64_t i = 0; i < queries.size(); ++i) {
    queries.data()[i] = references.data()[i] + 0.3f * queries.data()[i];
  }
  return queries;
}

TEST(EvaluateDistanceMatrix, EqualsMatchPlacesAndEvaluateOnTheAskedQueries) {
  const Tensor references = RandomMatrix(30, 8, 1);
  const Tensor distances = Distances(DistanceKind::kCosine, NearQueries(references, 2), references);
  const RecordedGroundTruth truth = RecordedGroundTruth::FromSource(Tolerance(1), 30, 28);
  EvaluationOptions options;
  options.queries = "2:3:20";
  const DistanceEvaluation e =
      EvaluateDistanceMatrix(distances.data(), 28, 30, truth, {{"distances", "test"}}, options);
  EXPECT_THAT(e.query_indices, ElementsAre(2, 5, 8, 11, 14, 17, 20));
  Tensor rows({7, 30});
  for (int64_t i = 0; i < 7; ++i) {
    std::copy_n(distances.data() + e.query_indices[i] * 30, 30, rows.data() + i * 30);
  }
  // The default window is the frame tolerance; kMaxRecallN nearest references per query.
  const std::vector<QueryMatch> expected = MatchPlaces(rows, 1, kMaxRecallN);
  ASSERT_EQ(e.matches.size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(e.matches[i].best, expected[i].best);
    EXPECT_EQ(e.matches[i].quality, expected[i].quality);
    EXPECT_EQ(e.matches[i].top.size(), static_cast<size_t>(kMaxRecallN));
  }
  const EvaluationReport report = Evaluate(expected, truth.truth.Select(e.query_indices));
  // As text: NaN metrics compare equal there.
  EXPECT_EQ(e.summary.dump(), SummaryJson(report, e.summary["protocol"], e.query_indices).dump());
  const nlohmann::json& protocol = e.summary["protocol"];
  EXPECT_EQ(protocol["ground_truth"], Tolerance(1).ToJson());
  EXPECT_EQ(protocol["window"], 1);
  EXPECT_EQ(protocol["queries"], "2:3:20");
  EXPECT_EQ(protocol["distance"], "given");
  EXPECT_EQ(protocol["sources"], nlohmann::json({{"distances", "test"}}));
  EXPECT_TRUE(protocol["filter"].is_null());

  options.window = 4;
  options.queries.clear();
  const DistanceEvaluation all =
      EvaluateDistanceMatrix(distances.data(), 28, 30, truth, {}, options);
  EXPECT_EQ(all.query_indices.size(), 28u);
  EXPECT_EQ(all.summary["protocol"]["window"], 4);
  EXPECT_EQ(all.summary["protocol"]["queries"], "all");
}

TEST(EvaluateDistanceMatrix, ChecksTheShapeAndTheOptionsNamingTheFields) {
  const Tensor distances({3, 4}, 0.5f);
  RecordedGroundTruth truth = RecordedGroundTruth::FromSource(Tolerance(0), 5, 3);
  truth.what = "ground_truth (array)";
  EXPECT_THAT(ErrorMessageOf([&] {
                EvaluateDistanceMatrix(distances.data(), 3, 4, truth, {}, EvaluationOptions{});
              }),
              HasSubstr("ground_truth (array)"));
  truth = RecordedGroundTruth::FromSource(Tolerance(0), 4, 3);
  EvaluationOptions options;
  options.window = -1;
  EXPECT_EQ(
      ErrorMessageOf([&] { EvaluateDistanceMatrix(distances.data(), 3, 4, truth, {}, options); }),
      "EvaluationOptions::window must be >= 0, got -1");
  options.window.reset();
  options.queries = "0:5";
  EXPECT_EQ(
      ErrorMessageOf([&] { EvaluateDistanceMatrix(distances.data(), 3, 4, truth, {}, options); }),
      "EvaluationOptions::queries 0:5: index 5 is outside the 3 queries (0..2)");
}

TEST(EvaluateFiles, DistanceFileAndDescriptorFilesGiveTheSameMetrics) {
  TempDir dir;
  const Tensor references = RandomMatrix(30, 8, 3);
  const Tensor queries = NearQueries(references, 4);
  const std::string q = (dir / "q.npy").string(), r = (dir / "r.npy").string();
  const std::string d = (dir / "d.npy").string();
  WriteNpy(q, queries);
  WriteNpy(r, references);
  WriteNpy(d, Distances(DistanceKind::kCosine, queries, references));
  EvaluateFilesOptions from_distances;
  from_distances.distances = d;
  from_distances.ground_truth = Tolerance(2);
  from_distances.evaluation.queries = "1:20";
  from_distances.evaluation.out_dir = (dir / "out").string();
  const DistanceEvaluation a = EvaluateFiles(from_distances);
  EXPECT_EQ(a.summary["protocol"]["distance"], "given");
  EXPECT_EQ(a.summary["protocol"]["window"], 2);
  EXPECT_EQ(ReadJsonObject((dir / "out" / "summary.json").string(), "summary")["recall_at_1"],
            a.summary["recall_at_1"]);
  EXPECT_TRUE(std::filesystem::exists(dir / "out" / "pr_paper.csv"));

  EvaluateFilesOptions from_descriptors = from_distances;
  from_descriptors.distances.clear();
  from_descriptors.query_descriptors = q;
  from_descriptors.reference_descriptors = r;
  from_descriptors.evaluation.out_dir.clear();
  const DistanceEvaluation b = EvaluateFiles(from_descriptors);
  EXPECT_EQ(b.summary["protocol"]["distance"], "cosine");
  EXPECT_EQ(b.query_indices, a.query_indices);
  ASSERT_EQ(b.matches.size(), a.matches.size());
  for (size_t i = 0; i < a.matches.size(); ++i) EXPECT_EQ(b.matches[i].top, a.matches[i].top);
  for (const char* key : {"recall_at_1", "recall_at_5", "max_f1_paper", "auprc"}) {
    EXPECT_NEAR(b.summary[key].get<double>(), a.summary[key].get<double>(), 1e-6) << key;
  }
}

TEST(EvaluateFiles, BadOptionsNameTheFields) {
  EvaluateFilesOptions o;
  o.ground_truth = Tolerance(0);
  EXPECT_THAT(ErrorMessageOf([&] { EvaluateFiles(o); }),
              HasSubstr("give either EvaluateFilesOptions::distances or both"));
  o.query_descriptors = "q.npy";
  EXPECT_THAT(ErrorMessageOf([&] { EvaluateFiles(o); }),
              HasSubstr("EvaluateFilesOptions::reference_descriptors go together"));
  o.query_descriptors.clear();
  o.distances = "d.npy";
  o.distance = DistanceKind::kSad;
  EXPECT_THAT(ErrorMessageOf([&] { EvaluateFiles(o); }),
              HasSubstr("EvaluateFilesOptions::distance applies to"));
  o.distance.reset();
  o.ground_truth = GroundTruthSource{};
  EXPECT_EQ(ErrorMessageOf([&] { EvaluateFiles(o); }),
            "evaluating needs a ground truth: give EvaluateFilesOptions::ground_truth");
  o.ground_truth = Tolerance(0);
  o.evaluation.queries = "4:1";
  EXPECT_THAT(ErrorMessageOf([&] { EvaluateFiles(o); }),
              HasSubstr("EvaluationOptions::queries \"4:1\""));
}

}  // namespace
}  // namespace vprfilter
