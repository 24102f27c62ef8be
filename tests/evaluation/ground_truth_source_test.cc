// The ground truth as a user names it (GroundTruthSpec, FILE.mat:VAR): one parser behind the
// CLI's --gt-* flags and vprfilter.match's gt_* keywords.

#include "vprfilter/evaluation/ground_truth_source.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <functional>

#include "test_support.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;
using testing::ErrorMessageOf;

// A spec with the fields `set` gives (designated initializers would warn about the others).
GroundTruthSpec Spec(const std::function<void(GroundTruthSpec&)>& set) {
  GroundTruthSpec spec;
  set(spec);
  return spec;
}
using ::testing::HasSubstr;

TEST(MatGroundTruthSource, OnlyASuffixAfterDotMatColonNamesTheVariable) {
  const GroundTruthSource plain = MatGroundTruthSource("gt.mat", "GroundTruthSpec::matrix");
  EXPECT_EQ(plain.kind, GroundTruthKind::kMat);
  EXPECT_EQ(plain.file, "gt.mat");
  EXPECT_EQ(plain.mat_variable, "GPSMatrix");  // the authors' name
  const GroundTruthSource named = MatGroundTruthSource("a:b/gt.mat:truth", "matrix");
  EXPECT_EQ(named.file, "a:b/gt.mat");  // a ':' before the extension belongs to the path
  EXPECT_EQ(named.mat_variable, "truth");
  EXPECT_EQ(MatGroundTruthSource("C:/gt.mat", "matrix").file, "C:/gt.mat");
  EXPECT_THAT(ErrorMessageOf([] { MatGroundTruthSource("gt.mat:", "GroundTruthSpec::matrix"); }),
              HasSubstr("GroundTruthSpec::matrix gt.mat:: empty variable name after ':' "
                        "(expected FILE.mat:VAR)"));
}

TEST(GroundTruthSpec, EachSourceBecomesItsKind) {
  EXPECT_EQ(GroundTruthSpec{}.ToSource().kind, GroundTruthKind::kNone);
  const GroundTruthSource tolerance = Spec([](auto& s) { s.tolerance = 3; }).ToSource();
  EXPECT_EQ(tolerance.kind, GroundTruthKind::kFrameTolerance);
  EXPECT_EQ(tolerance.tolerance, 3);
  const GroundTruthSource mat = Spec([](auto& s) { s.matrix = "x.mat:V"; }).ToSource();
  EXPECT_EQ(mat.kind, GroundTruthKind::kMat);
  EXPECT_EQ(mat.file, "x.mat");
  EXPECT_EQ(mat.mat_variable, "V");
  const GroundTruthSource npy = Spec([](auto& s) { s.npy = "gt.npy"; }).ToSource();
  EXPECT_EQ(npy.kind, GroundTruthKind::kNpy);
  EXPECT_EQ(npy.file, "gt.npy");
  const GroundTruthSource csv = Spec([](auto& s) { s.csv = "gt.csv"; }).ToSource();
  EXPECT_EQ(csv.kind, GroundTruthKind::kCsv);
  EXPECT_EQ(csv.file, "gt.csv");
  const GroundTruthSpec gps_spec = Spec([](auto& s) {
    s.gps = {"r.csv", "q.csv"};
    s.radius_m = 25;
  });
  const GroundTruthSource gps = gps_spec.ToSource();
  EXPECT_EQ(gps.kind, GroundTruthKind::kGps);
  EXPECT_EQ(gps.reference_csv, "r.csv");
  EXPECT_EQ(gps.query_csv, "q.csv");
  EXPECT_EQ(gps.radius_m, 25);
}

TEST(GroundTruthSpec, ConflictsAndBadValuesNameTheFields) {
  EXPECT_EQ(ErrorMessageOf([] {
              Spec([](auto& s) {
                s.tolerance = 0;
                s.npy = "x.npy";
              }).ToSource();
            }),
            "give one ground truth source: GroundTruthSpec::tolerance, GroundTruthSpec::matrix, "
            "GroundTruthSpec::npy, GroundTruthSpec::csv or GroundTruthSpec::gps");
  EXPECT_EQ(ErrorMessageOf([] { Spec([](auto& s) {
                                  s.gps = {"r", "q"};
                                }).ToSource(); }),
            "GroundTruthSpec::gps needs GroundTruthSpec::radius_m (metres)");
  EXPECT_EQ(ErrorMessageOf([] { Spec([](auto& s) { s.radius_m = 5; }).ToSource(); }),
            "GroundTruthSpec::radius_m needs GroundTruthSpec::gps");
  EXPECT_THAT(ErrorMessageOf([] { Spec([](auto& s) { s.tolerance = -1; }).ToSource(); }),
              HasSubstr("GroundTruthSource::tolerance must be >= 0, got -1"));
  EXPECT_THAT(ErrorMessageOf([] { Spec([](auto& s) { s.npy = ""; }).ToSource(); }),
              HasSubstr("GroundTruthSource::file is required"));
}

TEST(SelectEvaluatedQueries, WarnsNamingTheOriginalQueriesWithoutAMatch) {
  const GroundTruth truth(4, {{0}, {}, {2}, {}});
  std::vector<std::string> warnings;
  const GroundTruth selected = SelectEvaluatedQueries(
      truth, {3, 2, 1}, [&](const std::string& w) { warnings.push_back(w); });
  EXPECT_EQ(selected.num_queries(), 3);
  EXPECT_THAT(selected.QueriesWithoutMatch(), ElementsAre(0, 2));
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_THAT(warnings[0], HasSubstr("2 of 3 queries have no true match (query 3 1)"));
}

TEST(RecordedGroundTruth, FromSourceKeepsTheRecordAndTheDefaultWindow) {
  GroundTruthSource source;
  source.kind = GroundTruthKind::kFrameTolerance;
  source.tolerance = 2;
  const RecordedGroundTruth g = RecordedGroundTruth::FromSource(source, 6, 5);
  EXPECT_EQ(g.truth.num_references(), 6);
  EXPECT_EQ(g.truth.num_queries(), 5);
  EXPECT_EQ(g.record, source.ToJson());
  EXPECT_EQ(g.default_window, 2);
}

}  // namespace
}  // namespace vprfilter
