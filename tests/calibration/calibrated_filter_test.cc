#include "vprfilter/calibration/calibrated_filter.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>
#include <set>

#include "test_support.h"
#include "vprfilter/calibration/random_filter.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/filtering/feature_map_filter.h"

namespace vprfilter {
namespace {

using nlohmann::json;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

SetResult SampleSet(int64_t query) {
  SetResult r;
  r.set = {query, query, {query + 50, 3, 900}};
  r.objective_unfiltered = 12.5;
  r.selected_channels = {7, 2, 9, 4};
  r.best_iteration = 1;
  r.seconds = 3.25;
  r.curve = {{2, 14.0, 20.0, 34.0, 14.5, {}},
             {4, 15.0, 19.0, 34.0, 15.25, {}},
             {6, 13.0, 21.0, 34.0, 15.5, {}}};
  return r;
}

CalibrationRecord SampleRecord() {
  CalibrationRecord record;
  record.model = {"tiny",
                  {{"tiny.prototxt", std::string(64, 'a'), ModelFileRole::kModel},
                   {"tiny.caffemodel", std::string(64, 'b'), ModelFileRole::kWeights}}};
  record.filter_layer = "relu2";
  record.extract_layer = "relu5";
  record.channels = 10;
  record.sets = {SampleSet(100), SampleSet(105)};
  record.votes = {0, 0, 2, 0, 2, 0, 0, 2, 0, 2};
  record.removed_channels = {2, 4, 7, 9};
  record.options = {{"batch", 2}, {"vote", 0.66}};
  record.seed = 7;
  record.timings = {{"total_seconds", 6.5}};
  return record;
}

TEST(CalibratedFilterTest, WritesAFilterFileThatReadsBack) {
  testing::TempDir dir;
  const std::string path = (dir / "filter.json").string();
  WriteCalibratedFilter(path, SampleRecord());
  const FeatureMapFilter filter = ReadFeatureMapFilter(path);
  EXPECT_EQ(filter.filter_layer, "relu2");
  EXPECT_THAT(filter.removed_channels, ElementsAre(2, 4, 7, 9));
  const json& x = filter.extra;
  EXPECT_EQ(x["extract_layer"], "relu5");
  EXPECT_EQ(x["channels"], 10);
  EXPECT_EQ(x["num_sets"], 2);
  EXPECT_EQ(x["seed"], 7);
  EXPECT_EQ(x["options"]["batch"], 2);
  EXPECT_EQ(x["timings"]["total_seconds"], 6.5);
  EXPECT_FALSE(x["tool_version"].get<std::string>().empty());
  EXPECT_EQ(x["model"]["files"][1]["role"], "weights");
  EXPECT_EQ(x["sets"][0]["indices"], json({100, 100, 150, 3, 900}));
  EXPECT_EQ(x["sets"][0]["curve"][1]["best_single"], 15.25);
  EXPECT_EQ(x["votes"][2], 2);

  const auto sets = SetResultsFromJson(x, path);
  ASSERT_EQ(sets.size(), 2u);
  const SetResult expected = SampleSet(105);
  EXPECT_EQ(sets[1].set.query, 105);
  EXPECT_EQ(sets[1].set.negatives, expected.set.negatives);
  EXPECT_EQ(sets[1].selected_channels, expected.selected_channels);
  EXPECT_EQ(sets[1].best_iteration, 1);
  EXPECT_EQ(sets[1].seconds, 3.25);
  EXPECT_EQ(sets[1].objective_unfiltered, 12.5);
  ASSERT_EQ(sets[1].curve.size(), 3u);
  EXPECT_EQ(sets[1].curve[2].num_removed, 6);
  EXPECT_EQ(sets[1].curve[2].objective, 13.0);
  EXPECT_EQ(sets[1].curve[2].positive_distance, 21.0);
  EXPECT_EQ(sets[1].curve[2].negative_distance, 34.0);
  EXPECT_EQ(sets[1].curve[2].best_single, 15.5);
  // The array form (a checkpoint) reads the same.
  EXPECT_EQ(SetResultsFromJson(x["sets"]).size(), 2u);
}

// The paper's options write no key of the variants; a validated cut's and a joint search's
// records read back.
TEST(CalibratedFilterTest, VariantKeysOnlyWhenSetAndTheyReadBack) {
  const json plain = CalibrationToJson(SampleRecord());
  EXPECT_FALSE(plain.contains("joint"));
  for (const char* key : {"removal_order", "own_best_iteration", "validation_seconds"}) {
    EXPECT_FALSE(plain["sets"][0].contains(key)) << key;
  }
  EXPECT_FALSE(plain["sets"][0]["curve"][0].contains("validation_objective"));

  CalibrationRecord record = SampleRecord();
  SetResult& validated = record.sets[1];
  validated.removal_order = {7, 2, 9, 4, 1, 3};
  validated.validation = {0.5, 0.25, 0.125};
  validated.own_best_iteration = 2;
  validated.validation_seconds = 0.75;
  SetResult joint = SampleSet(0);
  joint.set = {};
  joint.removal_order = {7, 2, 9, 4, 5, 6};
  record.joint = joint;
  const json doc = CalibrationToJson(record);
  EXPECT_EQ(doc["sets"][1]["curve"][2]["validation_objective"], 0.125);
  EXPECT_FALSE(doc["joint"].contains("indices"));
  const std::vector<SetResult> sets = SetResultsFromJson(doc);
  EXPECT_TRUE(sets[0].removal_order.empty());
  EXPECT_EQ(sets[0].own_best_iteration, -1);
  EXPECT_EQ(sets[1].removal_order, validated.removal_order);
  EXPECT_EQ(sets[1].validation, validated.validation);
  EXPECT_EQ(sets[1].own_best_iteration, 2);
  EXPECT_EQ(sets[1].validation_seconds, 0.75);
  const SetResult read = JointResultFromJson(doc["joint"], "joint");
  EXPECT_EQ(read.removal_order, joint.removal_order);
  EXPECT_EQ(read.selected_channels, joint.selected_channels);
  EXPECT_EQ(read.curve.size(), 3u);
  // A curve with the validation in some records only is broken.
  json broken = doc;
  broken["sets"][1]["curve"][0].erase("validation_objective");
  EXPECT_THAT(testing::ErrorMessageOf([&] { SetResultsFromJson(broken, "f.json"); }),
              HasSubstr("f.json: set 1: \"validation_objective\" must be in every record"));
}

TEST(CalibratedFilterTest, RejectsInconsistentRecords) {
  testing::TempDir dir;
  const std::string path = (dir / "filter.json").string();
  CalibrationRecord record = SampleRecord();
  record.removed_channels = {2, 10};
  EXPECT_THROW(WriteCalibratedFilter(path, record), Error);
  record = SampleRecord();
  record.votes.pop_back();
  EXPECT_THROW(WriteCalibratedFilter(path, record), Error);
  record = SampleRecord();
  record.channels = 0;
  EXPECT_THROW(WriteCalibratedFilter(path, record), Error);
  EXPECT_FALSE(std::filesystem::exists(path));
}

TEST(CalibratedFilterTest, SetResultsFromJsonNamesTheBrokenKey) {
  json doc = CalibrationToJson(SampleRecord());
  doc["sets"][1]["curve"][0].erase("objective");
  try {
    SetResultsFromJson(doc, "filter file f.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_THAT(e.what(),
                HasSubstr("filter file f.json: set 1: \"curve\"[0]: missing \"objective\""));
  }
  doc = CalibrationToJson(SampleRecord());
  doc["sets"][0]["indices"] = {1, 2};
  EXPECT_THROW(SetResultsFromJson(doc), Error);
  doc = CalibrationToJson(SampleRecord());
  doc["sets"][0]["selected_channels"] = {1.5};
  EXPECT_THROW(SetResultsFromJson(doc), Error);
  doc = CalibrationToJson(SampleRecord());
  doc["sets"][0]["best_iteration"] = 3;
  EXPECT_THROW(SetResultsFromJson(doc), Error);
  EXPECT_THROW(SetResultsFromJson(json::object()), Error);
}

TEST(RandomFilterTest, SameCountSameLayerDistinctChannels) {
  FeatureMapFilter like;
  like.filter_layer = "relu2";
  like.removed_channels = {3, 1, 250, 17, 90};
  like.extra = {
      {"channels", 256}, {"extract_layer", "relu5"}, {"model", {{"name", "m"}}}, {"votes", {1, 2}}};
  const FeatureMapFilter a = MakeRandomFilter(like, "like.json", {});
  EXPECT_EQ(a.filter_layer, "relu2");
  ASSERT_EQ(a.removed_channels.size(), 5u);
  EXPECT_TRUE(std::is_sorted(a.removed_channels.begin(), a.removed_channels.end()));
  EXPECT_EQ(std::set<int64_t>(a.removed_channels.begin(), a.removed_channels.end()).size(), 5u);
  for (int64_t c : a.removed_channels) EXPECT_LT(c, 256);
  EXPECT_EQ(a.extra["extract_layer"], "relu5");
  EXPECT_EQ(a.extra["model"]["name"], "m");
  EXPECT_EQ(a.extra["channels"], 256);
  EXPECT_EQ(a.extra["random_control"], json({{"like", "like.json"}, {"seed", 1}}));
  EXPECT_FALSE(a.extra.contains("votes"));  // the control filter has no votes of its own

  EXPECT_EQ(MakeRandomFilter(like, "like.json", {}).removed_channels, a.removed_channels);
  RandomFilterOptions other;
  other.seed = 2;
  EXPECT_NE(MakeRandomFilter(like, "like.json", other).removed_channels, a.removed_channels);
}

TEST(RandomFilterTest, GoldenDraw) {
  // The documented mapping (docs/calibration_sets.md) over 0..9, seed 42, 4 channels; computed by
  // the same independent Python implementation as the calibration-set golden test.
  FeatureMapFilter like;
  like.filter_layer = "conv";
  like.removed_channels = {0, 1, 2, 3};
  RandomFilterOptions options;
  options.seed = 42;
  options.channels = 10;
  EXPECT_THAT(MakeRandomFilter(like, "x.json", options).removed_channels, ElementsAre(0, 4, 6, 7));
}

TEST(RandomFilterTest, UniformOverChannels) {
  FeatureMapFilter like;
  like.filter_layer = "relu2";
  like.removed_channels = {0, 1, 2};
  RandomFilterOptions options;
  options.channels = 6;
  std::vector<int> counts(6, 0);
  for (uint64_t seed = 0; seed < 6000; ++seed) {
    options.seed = seed;
    for (int64_t c : MakeRandomFilter(like, "x", options).removed_channels) ++counts[c];
  }
  for (int c : counts) EXPECT_NEAR(c, 3000, 200);  // each channel in half the draws
}

TEST(RandomFilterTest, NeedsTheChannelCount) {
  FeatureMapFilter like;
  like.filter_layer = "relu2";
  like.removed_channels = {1, 2};
  try {
    MakeRandomFilter(like, "hand.json", {});
    FAIL();
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("hand.json"));
    EXPECT_THAT(e.what(), HasSubstr("RandomFilterOptions::channels"));
  }
  RandomFilterOptions options;
  options.channels = 1;
  EXPECT_THROW(MakeRandomFilter(like, "hand.json", options), Error);  // 2 of 1 channel
  like.extra["channels"] = 8;
  options.channels = 9;
  EXPECT_THROW(MakeRandomFilter(like, "hand.json", options), Error);  // disagreement
  like.extra["channels"] = "8";
  EXPECT_THROW(MakeRandomFilter(like, "hand.json", {}), Error);
}

}  // namespace
}  // namespace vprfilter
