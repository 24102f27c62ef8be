#include "vprfilter/evaluation/ground_truth.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <matio.h>

#include <fstream>
#include <functional>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using vprfilter::testing::TempDir;
using vprfilter::testing::WriteTestFile;

std::vector<int64_t> MatchList(const GroundTruth& truth, int64_t query) {
  const auto m = truth.Matches(query);
  return {m.begin(), m.end()};
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(GroundTruth, FrameToleranceIsABandClippedAtTheEnds) {
  const auto truth = GroundTruth::FromFrameTolerance(5, 4, 1);
  EXPECT_EQ(truth.num_references(), 5);
  EXPECT_EQ(truth.num_queries(), 4);
  EXPECT_THAT(MatchList(truth, 0), ElementsAre(0, 1));
  EXPECT_THAT(MatchList(truth, 3), ElementsAre(2, 3, 4));
  EXPECT_TRUE(truth.IsMatch(2, 1));
  EXPECT_FALSE(truth.IsMatch(3, 1));
  EXPECT_EQ(truth.num_true(), 2 + 3 + 3 + 3);
  EXPECT_THROW(GroundTruth::FromFrameTolerance(5, 4, -1), Error);
}

TEST(GroundTruth, QueriesBeyondTheReferencesHaveNoMatch) {
  const auto truth = GroundTruth::FromFrameTolerance(3, 6, 1);
  EXPECT_THAT(truth.QueriesWithoutMatch(), ElementsAre(4, 5));
  EXPECT_TRUE(truth.HasMatch(3));
}

TEST(GroundTruth, ListsAreSortedDeduplicatedAndChecked) {
  const GroundTruth truth(4, {{3, 1, 3}, {}});
  EXPECT_THAT(MatchList(truth, 0), ElementsAre(1, 3));
  EXPECT_THAT(truth.QueriesWithoutMatch(), ElementsAre(1));
  EXPECT_THAT(ErrorOf([] { GroundTruth(4, {{4}}); }), HasSubstr("reference 4"));
  EXPECT_THROW(truth.Matches(2), Error);
}

TEST(GroundTruth, SelectKeepsTheListedQueriesInOrder) {
  const auto truth = GroundTruth::FromFrameTolerance(10, 10, 0);
  const auto subset = truth.Select({7, 2, 7});
  EXPECT_EQ(subset.num_queries(), 3);
  EXPECT_EQ(subset.num_references(), 10);
  EXPECT_THAT(MatchList(subset, 0), ElementsAre(7));
  EXPECT_THAT(MatchList(subset, 1), ElementsAre(2));
  EXPECT_THROW(truth.Select({10}), Error);
}

TEST(GroundTruth, SelectReferencesRenumbersAndDropsTheUnlisted) {
  // References 3..6 of a 10 x 10 band with tolerance 1, listed out of order.
  const auto truth = GroundTruth::FromFrameTolerance(10, 10, 1);
  const auto subset = truth.SelectReferences({5, 3, 4, 6});
  EXPECT_EQ(subset.num_references(), 4);
  EXPECT_EQ(subset.num_queries(), 10);
  EXPECT_THAT(MatchList(subset, 0), ElementsAre());         // its references 0, 1 are not listed
  EXPECT_THAT(MatchList(subset, 2), ElementsAre(1));        // reference 3
  EXPECT_THAT(MatchList(subset, 4), ElementsAre(0, 1, 2));  // references 5, 3, 4 -> sorted
  EXPECT_THAT(MatchList(subset, 7), ElementsAre(3));        // reference 6
  EXPECT_THAT(ErrorOf([&] { truth.SelectReferences({10}); }), HasSubstr("reference 10"));
  EXPECT_THAT(ErrorOf([&] { truth.SelectReferences({2, 2}); }), HasSubstr("listed twice"));
}

TEST(GroundTruth, ShapeMismatchStatesBothShapes) {
  const auto truth = GroundTruth::FromFrameTolerance(4, 3, 0);
  EXPECT_NO_THROW(truth.CheckShape(4, 3, "--ground-truth gt.mat"));
  const std::string message = ErrorOf([&] { truth.CheckShape(3, 4, "--ground-truth gt.mat"); });
  EXPECT_THAT(message, HasSubstr("--ground-truth gt.mat"));
  EXPECT_THAT(message, HasSubstr("4 references x 3 queries"));
  EXPECT_THAT(message, HasSubstr("3 references x 4 queries"));
}

TEST(GroundTruthCsv, Pairs) {
  TempDir dir;
  WriteTestFile(dir / "gt.csv", "query,reference\n0,2\n2, 1\r\n0,0\n");
  const auto truth = ReadCsvGroundTruth((dir / "gt.csv").string(), 3, 4);
  EXPECT_EQ(truth.num_queries(), 4);
  EXPECT_THAT(MatchList(truth, 0), ElementsAre(0, 2));
  EXPECT_THAT(MatchList(truth, 2), ElementsAre(1));
  EXPECT_THAT(truth.QueriesWithoutMatch(), ElementsAre(1, 3));
  const auto inferred = ReadCsvGroundTruth((dir / "gt.csv").string());
  EXPECT_EQ(inferred.num_references(), 3);
  EXPECT_EQ(inferred.num_queries(), 3);
}

TEST(GroundTruthCsv, InclusiveRangesInAnyColumnOrder) {
  TempDir dir;
  WriteTestFile(dir / "gt.csv", "first,last,query\n1,3,0\n0,0,1\n");
  const auto truth = ReadCsvGroundTruth((dir / "gt.csv").string());
  EXPECT_EQ(truth.num_references(), 4);
  EXPECT_THAT(MatchList(truth, 0), ElementsAre(1, 2, 3));
  EXPECT_THAT(MatchList(truth, 1), ElementsAre(0));
}

TEST(GroundTruthCsv, Errors) {
  TempDir dir;
  auto read = [&](const std::string& text, int64_t refs = -1, int64_t queries = -1) {
    WriteTestFile(dir / "gt.csv", text);
    return ErrorOf([&] { ReadCsvGroundTruth((dir / "gt.csv").string(), refs, queries); });
  };
  EXPECT_THAT(read("q,r\n0,1\n"), HasSubstr("query,reference"));
  EXPECT_THAT(read(""), HasSubstr("header"));
  EXPECT_THAT(read("query,reference\n0,x\n"), HasSubstr("line 2"));
  EXPECT_THAT(read("query,reference\n0,-1\n"), HasSubstr("0-based index"));
  EXPECT_THAT(read("query,reference\n0,1.5\n"), HasSubstr("0-based index"));
  EXPECT_THAT(read("query,reference\n0\n"), HasSubstr("expected 2"));
  EXPECT_THAT(read("query,first,last\n0,3,2\n"), HasSubstr("before 'first'"));
  EXPECT_THAT(read("query,reference\n0,5\n", 5, 1), HasSubstr("5 references x 1 queries"));
  EXPECT_THAT(ErrorOf([&] { ReadCsvGroundTruth((dir / "missing.csv").string()); }),
              HasSubstr("missing.csv"));
  // Found by fuzzing: with the shape inferred, one line's index sized the whole ground truth.
  EXPECT_THAT(read("query,reference\n1000000000000,0\n"),
              HasSubstr("column 'query' must be a 0-based index below 10000000"));
  std::string many = "query,first,last\n";
  for (int q = 0; q < 8; ++q) many += std::to_string(q) + ",0,9999999\n";
  EXPECT_THAT(read(many),
              HasSubstr("line 8: the ranges so far hold more than 67108864 true pairs"));
}

TEST(GroundTruthNpy, ReferencesByQueriesNotTransposed) {
  TempDir dir;
  // 3 references x 2 queries: query 0 matches reference 2, query 1 matches references 0 and 1.
  WriteNpy((dir / "gt.npy").string(), Tensor({3, 2}, std::vector<float>{0, 1, 0, 0.5f, 1, 0}));
  const auto truth = ReadNpyGroundTruth((dir / "gt.npy").string());
  EXPECT_EQ(truth.num_references(), 3);
  EXPECT_EQ(truth.num_queries(), 2);
  EXPECT_THAT(MatchList(truth, 0), ElementsAre(2));
  EXPECT_THAT(MatchList(truth, 1), ElementsAre(0, 1));
  WriteNpy((dir / "bad.npy").string(), Tensor({3}, 1.0f));
  EXPECT_THAT(ErrorOf([&] { ReadNpyGroundTruth((dir / "bad.npy").string()); }), HasSubstr("2-D"));
}

TEST(GroundTruthGps, LatLonUsesHaversineMetres) {
  TempDir dir;
  // 0.001 degrees of longitude on the equator: 6371000 * 0.001 * pi / 180 = 111.19 m.
  WriteTestFile(dir / "ref.csv", "lat,lon\n0,0\n0,0.001\n10,0\n");
  WriteTestFile(dir / "query.csv", "lon,lat\n0,0\n0.0005,0\n");
  const auto near =
      GroundTruth::FromGps((dir / "ref.csv").string(), (dir / "query.csv").string(), 111.0);
  EXPECT_EQ(near.num_references(), 3);
  EXPECT_THAT(MatchList(near, 0), ElementsAre(0));
  EXPECT_THAT(MatchList(near, 1), ElementsAre(0, 1));
  const auto far =
      GroundTruth::FromGps((dir / "ref.csv").string(), (dir / "query.csv").string(), 111.3);
  EXPECT_THAT(MatchList(far, 0), ElementsAre(0, 1));
}

TEST(GroundTruthGps, EastingNorthingUsesEuclideanMetres) {
  TempDir dir;
  WriteTestFile(dir / "ref.csv", "easting,northing\n0,0\n30,40\n-50,0.5\n");
  WriteTestFile(dir / "query.csv", "easting,northing\n0,0\n");
  const auto truth =
      GroundTruth::FromGps((dir / "ref.csv").string(), (dir / "query.csv").string(), 50.0);
  EXPECT_THAT(MatchList(truth, 0), ElementsAre(0, 1));
  const auto tight =
      GroundTruth::FromGps((dir / "ref.csv").string(), (dir / "query.csv").string(), 49.9);
  EXPECT_THAT(MatchList(tight, 0), ElementsAre(0));
}

TEST(GroundTruthGps, Errors) {
  TempDir dir;
  WriteTestFile(dir / "latlon.csv", "lat,lon\n0,0\n");
  WriteTestFile(dir / "utm.csv", "easting,northing\n0,0\n");
  WriteTestFile(dir / "xy.csv", "x,y\n0,0\n");
  const auto p = [&](const char* name) { return (dir / name).string(); };
  EXPECT_THAT(ErrorOf([&] { GroundTruth::FromGps(p("latlon.csv"), p("utm.csv"), 10); }),
              HasSubstr("both"));
  EXPECT_THAT(ErrorOf([&] { GroundTruth::FromGps(p("xy.csv"), p("utm.csv"), 10); }),
              HasSubstr("easting,northing"));
  EXPECT_THROW(GroundTruth::FromGps(p("utm.csv"), p("utm.csv"), -1), Error);
}

// Writes `name` as a rows x cols MATLAB variable; `values` is column-major as MATLAB stores it.
bool WriteDenseMat(const std::string& path, enum mat_ft version, const std::string& name,
                   size_t rows, size_t cols, std::vector<double> values, bool as_logical) {
  mat_t* mat = Mat_CreateVer(path.c_str(), nullptr, version);
  if (mat == nullptr) return false;
  size_t dims[2] = {rows, cols};
  std::vector<uint8_t> logical(values.begin(), values.end());
  matvar_t* var = as_logical ? Mat_VarCreate(name.c_str(), MAT_C_UINT8, MAT_T_UINT8, 2, dims,
                                             logical.data(), MAT_F_LOGICAL)
                             : Mat_VarCreate(name.c_str(), MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims,
                                             values.data(), 0);
  const int rc = Mat_VarWrite(mat, var, MAT_COMPRESSION_NONE);
  Mat_VarFree(var);
  Mat_Close(mat);
  return rc == 0;
}

// A sparse rows x cols matrix in MATLAB's compressed-column form.
bool WriteSparseMat(const std::string& path, enum mat_ft version, size_t rows, size_t cols,
                    std::vector<mat_uint32_t> ir, std::vector<mat_uint32_t> jc,
                    std::vector<double> data) {
  mat_t* mat = Mat_CreateVer(path.c_str(), nullptr, version);
  if (mat == nullptr) return false;
  mat_sparse_t sparse{};
  sparse.nzmax = static_cast<mat_uint32_t>(ir.size());
  sparse.ir = ir.data();
  sparse.nir = static_cast<mat_uint32_t>(ir.size());
  sparse.jc = jc.data();
  sparse.njc = static_cast<mat_uint32_t>(jc.size());
  sparse.ndata = static_cast<mat_uint32_t>(data.size());
  sparse.data = data.data();
  size_t dims[2] = {rows, cols};
  matvar_t* var = Mat_VarCreate("GPSMatrix", MAT_C_SPARSE, MAT_T_DOUBLE, 2, dims, &sparse,
                                MAT_F_DONT_COPY_DATA);
  const int rc = Mat_VarWrite(mat, var, MAT_COMPRESSION_NONE);
  Mat_VarFree(var);
  Mat_Close(mat);
  return rc == 0;
}

TEST(GroundTruthMat, DenseDoubleAndLogicalAreReferencesByQueries) {
  TempDir dir;
  // 3 references x 2 queries, column-major: query 0 -> reference 2; query 1 -> references 0, 1.
  const std::vector<double> values = {0, 0, 1, 1, 1, 0};
  for (const bool logical : {false, true}) {
    const std::string path = (dir / "dense.mat").string();
    ASSERT_TRUE(WriteDenseMat(path, MAT_FT_MAT5, "GPSMatrix", 3, 2, values, logical));
    const auto truth = ReadMatGroundTruth(path);
    EXPECT_EQ(truth.num_references(), 3);
    EXPECT_EQ(truth.num_queries(), 2);
    EXPECT_THAT(MatchList(truth, 0), ElementsAre(2));
    EXPECT_THAT(MatchList(truth, 1), ElementsAre(0, 1));
  }
}

TEST(GroundTruthMat, SparseSkipsStoredZeros) {
  TempDir dir;
  const std::string path = (dir / "sparse.mat").string();
  // 4 references x 3 queries: query 0 -> {1, 3}, query 1 -> {} (a stored zero at 2), query 2 ->
  // {0}.
  ASSERT_TRUE(WriteSparseMat(path, MAT_FT_MAT5, 4, 3, {1, 3, 2, 0}, {0, 2, 3, 4}, {1, 1, 0, 1}));
  const auto truth = ReadMatGroundTruth(path);
  EXPECT_EQ(truth.num_references(), 4);
  EXPECT_EQ(truth.num_queries(), 3);
  EXPECT_THAT(MatchList(truth, 0), ElementsAre(1, 3));
  EXPECT_THAT(truth.QueriesWithoutMatch(), ElementsAre(1));
  EXPECT_THAT(MatchList(truth, 2), ElementsAre(0));
}

TEST(GroundTruthMat, Version73) {
  TempDir dir;
  const std::string dense = (dir / "dense73.mat").string();
  const std::string sparse = (dir / "sparse73.mat").string();
  if (!WriteDenseMat(dense, MAT_FT_MAT73, "GPSMatrix", 3, 2, {0, 0, 1, 1, 1, 0}, false)) {
    GTEST_SKIP() << "this matio was built without MATLAB v7.3 (HDF5) support";
  }
  EXPECT_THAT(MatchList(ReadMatGroundTruth(dense), 1), ElementsAre(0, 1));
  ASSERT_TRUE(WriteSparseMat(sparse, MAT_FT_MAT73, 4, 3, {1, 3, 2, 0}, {0, 2, 3, 4}, {1, 1, 1, 1}));
  const auto truth = ReadMatGroundTruth(sparse);
  EXPECT_EQ(truth.num_references(), 4);
  EXPECT_THAT(MatchList(truth, 0), ElementsAre(1, 3));
  EXPECT_THAT(MatchList(truth, 1), ElementsAre(2));
}

TEST(GroundTruthMat, Errors) {
  TempDir dir;
  const std::string path = (dir / "other.mat").string();
  ASSERT_TRUE(WriteDenseMat(path, MAT_FT_MAT5, "something", 1, 1, {1}, false));
  EXPECT_THAT(ErrorOf([&] { ReadMatGroundTruth(path); }), HasSubstr("'GPSMatrix' is missing"));
  EXPECT_EQ(ReadMatGroundTruth(path, "something").num_queries(), 1);
  WriteTestFile(dir / "text.mat", "not a mat file");
  EXPECT_THAT(ErrorOf([&] { ReadMatGroundTruth((dir / "text.mat").string()); }),
              HasSubstr("not a readable"));
  EXPECT_THAT(ErrorOf([&] { ReadMatGroundTruth((dir / "none.mat").string()); }),
              HasSubstr("does not exist"));
}

TEST(GroundTruthMatShared, NordlandIsABandOfTenFrames) {
  VPRFILTER_REQUIRE_SHARED("data/reference_files/Nordland_GPSMatrix.mat");
  const auto truth = ReadMatGroundTruth(
      (vprfilter::testing::SharedDirIfPresent() / "data/reference_files/Nordland_GPSMatrix.mat")
          .string());
  EXPECT_EQ(truth.num_references(), 4151);
  EXPECT_EQ(truth.num_queries(), 4151);
  std::vector<int64_t> band;
  for (int64_t r = 90; r <= 110; ++r) band.push_back(r);
  EXPECT_EQ(MatchList(truth, 100), band);
  EXPECT_EQ(MatchList(truth, 0).front(), 0);
  EXPECT_EQ(MatchList(truth, 0).back(), 10);
}

TEST(GroundTruthMatShared, OxfordIsNotSymmetricAndNotTransposed) {
  VPRFILTER_REQUIRE_SHARED("data/reference_files/OxfordRobotCar_GPSMatrix_30m.mat");
  const auto truth = ReadMatGroundTruth((vprfilter::testing::SharedDirIfPresent() /
                                         "data/reference_files/OxfordRobotCar_GPSMatrix_30m.mat")
                                            .string());
  EXPECT_EQ(truth.num_references(), 2025);
  EXPECT_EQ(truth.num_queries(), 2025);
  EXPECT_EQ(truth.num_true(), 152243);
  // Reference 0 is within 30 m of query 26, but reference 26 is not within 30 m of query 0: a
  // transposed reader would swap these.
  EXPECT_TRUE(truth.IsMatch(0, 26));
  EXPECT_FALSE(truth.IsMatch(26, 0));
  EXPECT_EQ(truth.Matches(26).size(), 39u);
}

}  // namespace
}  // namespace vprfilter
