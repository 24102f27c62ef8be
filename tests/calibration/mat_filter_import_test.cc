#include "vprfilter/calibration/mat_filter_import.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <matio.h>

#include <fstream>
#include <map>
#include <numeric>

#include "test_support.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr const char* kNordlandMat =
    "data/reference_files/Nordland_Exp1_finalMaps_filtLayer_7_extractLayer_15.mat";

// Writes a MATLAB v5 file with the given double matrices (column-major values).
struct MatVariable {
  size_t rows, cols;
  std::vector<double> values;
};
void WriteMat(const std::string& path, const std::map<std::string, MatVariable>& variables) {
  mat_t* mat = Mat_CreateVer(path.c_str(), nullptr, MAT_FT_MAT5);
  ASSERT_NE(mat, nullptr);
  for (const auto& [name, v] : variables) {
    size_t dims[2] = {v.rows, v.cols};
    matvar_t* var = Mat_VarCreate(name.c_str(), MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims,
                                  const_cast<double*>(v.values.data()), 0);
    ASSERT_NE(var, nullptr);
    Mat_VarWrite(mat, var, MAT_COMPRESSION_NONE);
    Mat_VarFree(var);
  }
  Mat_Close(mat);
}

// A valid small file: 4 maps, 2 sets.
std::map<std::string, MatVariable> SmallFilter() {
  return {{"finalScores", {2, 4, {1, 2, 2, 0, 3, 1, 4, 2}}},
          {"totalNumCalibImages", {1, 1, {2}}},
          {"diffRef", {1, 2, {1.5, 2.5}}},
          {"maxvalstore", {2, 4, {0, 0, 3.5, 4.5, 0, 0, 5.5, 6.5}}}};
}

std::string NordlandPath() { return (testing::SharedDirIfPresent() / kNordlandMat).string(); }

TEST(MatFilterImportTest, AuthorsNordlandFilterGivesTheir64Maps) {
  VPRFILTER_REQUIRE_SHARED(kNordlandMat);
  const FeatureMapFilter filter = ImportMatFilter(NordlandPath());
  EXPECT_EQ(filter.filter_layer, "relu2");
  ASSERT_EQ(filter.removed_channels.size(), 64u);
  // Ascending, 0-based: maps 11, 21, 28, 38, 49 of the file are the first removed.
  EXPECT_THAT(
      std::vector<int64_t>(filter.removed_channels.begin(), filter.removed_channels.begin() + 5),
      ElementsAre(10, 20, 27, 37, 48));
  EXPECT_TRUE(std::is_sorted(filter.removed_channels.begin(), filter.removed_channels.end()));

  const nlohmann::json& x = filter.extra;
  EXPECT_EQ(x["extract_layer"], "relu5");
  EXPECT_EQ(x["channels"], 256);
  EXPECT_EQ(x["num_sets"], 50);
  const auto votes = x["votes"].get<std::vector<int64_t>>();
  ASSERT_EQ(votes.size(), 256u);
  EXPECT_EQ(std::accumulate(votes.begin(), votes.end(), int64_t{0}), 6248);  // sum of |S_i|
  EXPECT_EQ(votes[0], 21);                                                   // map 1
  EXPECT_EQ(votes[166], 50);  // map 167: removed by every set
  EXPECT_EQ(votes[90], 0);    // map 91: by none
  for (int64_t c : filter.removed_channels) EXPECT_GT(votes[c], 33);

  EXPECT_FALSE(x.contains("model"));  // the file has no weights hash: absent, not invented
  const auto& source = x["source"];
  EXPECT_EQ(source["mat_file"], "Nordland_Exp1_finalMaps_filtLayer_7_extractLayer_15.mat");
  EXPECT_EQ(source["totalNumCalibImages"], 50);
  EXPECT_EQ(source["mean_map_count"], 124);
  ASSERT_EQ(source["finalMaps"].size(), 124u);
  EXPECT_EQ(source["finalMaps"][0], 166);  // map 167, 0-based

  ASSERT_EQ(x["sets"].size(), 50u);
  const auto& first = x["sets"][0];
  EXPECT_DOUBLE_EQ(first["objective_unfiltered"].get<double>(), 24.708505700012097);
  ASSERT_EQ(first["curve"].size(), 32u);  // 32 iterations of 4 maps
  EXPECT_EQ(first["curve"][0]["num_removed"], 4);
  EXPECT_DOUBLE_EQ(first["curve"][0]["best_single"].get<double>(), 39.320436229795803);
  EXPECT_EQ(first["curve"][31]["num_removed"], 128);
  EXPECT_DOUBLE_EQ(first["curve"][31]["best_single"].get<double>(), 198.46786857916032);
  for (const char* absent : {"indices", "selected_channels", "best_iteration", "seconds"}) {
    EXPECT_FALSE(first.contains(absent)) << absent;
  }
  EXPECT_FALSE(first["curve"][0].contains("objective"));
  EXPECT_FALSE(first["curve"][0].contains("positive_distance"));
}

TEST(MatFilterImportTest, ThresholdAndLayerNamesAreOptions) {
  VPRFILTER_REQUIRE_SHARED(kNordlandMat);
  MatFilterImportOptions options;
  // vote > 32, i.e. the paper text's "at least 66 %" (>= 33): 68 maps (method.md §5).
  options.vote_threshold = 0.64;
  options.filter_layer = "conv2";
  options.extract_layer = "conv5";
  const FeatureMapFilter filter = ImportMatFilter(NordlandPath(), options);
  EXPECT_EQ(filter.removed_channels.size(), 68u);
  EXPECT_EQ(filter.filter_layer, "conv2");
  EXPECT_EQ(filter.extra["extract_layer"], "conv5");
  EXPECT_EQ(filter.extra["options"]["vote"], 0.64);
}

TEST(MatFilterImportTest, BadFilesNameTheFile) {
  testing::TempDir dir;
  const std::string text = (dir / "not_a_mat.mat").string();
  std::ofstream(text) << "this is not a MATLAB file\n";
  try {
    ImportMatFilter(text);
    FAIL();
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr(text));
  }
  const std::string missing = (dir / "missing.mat").string();
  EXPECT_THROW(ImportMatFilter(missing), Error);
}

TEST(MatFilterImportTest, SmallSyntheticFile) {
  testing::TempDir dir;
  const std::string path = (dir / "small.mat").string();
  WriteMat(path, SmallFilter());
  const FeatureMapFilter filter = ImportMatFilter(path);
  EXPECT_THAT(filter.removed_channels, ElementsAre(0, 3));  // votes 2 > 0.66 x 2
  EXPECT_EQ(filter.extra["votes"], nlohmann::json({2, 0, 1, 2}));
  EXPECT_EQ(filter.extra["sets"][1]["objective_unfiltered"], 2.5);
  EXPECT_EQ(filter.extra["sets"][1]["curve"],
            nlohmann::json({{{"num_removed", 2}, {"best_single", 4.5}},
                            {{"num_removed", 4}, {"best_single", 6.5}}}));
  EXPECT_FALSE(filter.extra["source"].contains("finalMaps"));  // optional, absent in the file
}

TEST(MatFilterImportTest, WrongShapesAndContentsNameTheVariable) {
  testing::TempDir dir;
  const std::string path = (dir / "bad.mat").string();
  const auto error = [&](const std::string& name, const MatVariable& replacement) {
    auto variables = SmallFilter();
    variables[name] = replacement;
    WriteMat(path, variables);
    try {
      ImportMatFilter(path);
    } catch (const Error& e) {
      EXPECT_THAT(e.what(), HasSubstr(path));
      EXPECT_THAT(e.what(), HasSubstr("'" + name + "'"));
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_THAT(error("finalScores", {3, 2, {1, 2, 3, 4, 5, 6}}), HasSubstr("must be 2 x C"));
  EXPECT_THAT(error("finalScores", {2, 2, {1, 1, 1, 2}}), HasSubstr("repeats"));
  EXPECT_THAT(error("finalScores", {2, 2, {1, 1, 3, 2}}), HasSubstr("outside 1..2"));
  EXPECT_THAT(error("finalScores", {2, 2, {1, 3, 2, 2}}), HasSubstr("vote 3 is outside"));
  EXPECT_THAT(error("finalScores", {2, 2, {1, 0.5, 2, 2}}), HasSubstr("whole numbers"));
  EXPECT_THAT(error("totalNumCalibImages", {1, 2, {2, 2}}), HasSubstr("must be a scalar"));
  EXPECT_THAT(error("diffRef", {1, 3, {1, 2, 3}}), HasSubstr("has 3 values"));
  EXPECT_THAT(error("maxvalstore", {3, 1, {1, 2, 3}}), HasSubstr("must be totalNumCalibImages"));
  EXPECT_THAT(error("finalMaps", {1, 2, {1, 9}}), HasSubstr("outside 1..4"));
}

// Found by fuzzing: a set count the file's data does not confirm must not size anything.
TEST(MatFilterImportTest, HugeSetCountIsCheckedBeforeThePerSetRecords) {
  testing::TempDir dir;
  const std::string path = (dir / "huge.mat").string();
  for (const char* with : {"diffRef", "maxvalstore"}) {
    auto variables = SmallFilter();
    variables["totalNumCalibImages"] = {1, 1, {4e9}};
    variables.erase(std::string(with) == "diffRef" ? "maxvalstore" : "diffRef");
    WriteMat(path, variables);
    EXPECT_THAT(testing::ErrorMessageOf([&] { ImportMatFilter(path); }),
                HasSubstr(std::string("'") + with + "'"))
        << with;
  }
}

TEST(MatFilterImportTest, MissingVariableIsNamed) {
  VPRFILTER_REQUIRE_SHARED("data/reference_files/Nordland_GPSMatrix.mat");
  // A real .mat file without the filter variables.
  const std::string path =
      (testing::SharedDirIfPresent() / "data/reference_files/Nordland_GPSMatrix.mat").string();
  try {
    ImportMatFilter(path);
    FAIL();
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr(path));
    EXPECT_THAT(e.what(), HasSubstr("'totalNumCalibImages' is missing"));
  }
}

}  // namespace
}  // namespace vprfilter
