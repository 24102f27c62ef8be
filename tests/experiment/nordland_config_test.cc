// The shipped Nordland configs on the real thumbnails (skipped without the shared data): the test
// set they select, and the MobileNetV2 config end to end on a 40-frame subset.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "test_support.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/experiment/experiment.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAreArray;

const fs::path kConfigs = VPRFILTER_CONFIGS_DIR;

std::vector<int64_t> Iota(int64_t first, int64_t last) {
  std::vector<int64_t> v;
  for (int64_t i = first; i <= last; ++i) v.push_back(i);
  return v;
}

// The summer frames 187..201 (a tunnel) and 231, 234 are near-black (PROVENANCE.md); winter has
// no dark frame in the test range and no duplicate there.
TEST(NordlandConfig, SelectsThePapersTestRangeWithoutTheDarkFrames) {
  VPRFILTER_REQUIRE_SHARED("data/Nordland_64x32/summer");
  for (const char* name : {"nordland_squeezenet.json", "nordland_mobilenetv2.json"}) {
    const ExperimentConfig config = ReadExperimentConfig((kConfigs / name).string());
    EXPECT_THAT(config.calibration_queries, ElementsAreArray(Iota(121, 170))) << name;
    const ExperimentTestSet set = SelectExperimentTestSet(config, ListImages(config.query_dir),
                                                          ListImages(config.reference_dir));
    std::vector<int64_t> dark = Iota(187, 201);
    dark.push_back(231);
    dark.push_back(234);
    EXPECT_THAT(set.excluded_dark, ElementsAreArray(dark)) << name;
    EXPECT_TRUE(set.excluded_duplicate.empty()) << name;
    EXPECT_EQ(set.queries.size(), 200u - dark.size()) << name;
    EXPECT_THAT(set.references, ElementsAreArray(Iota(176, 375))) << name;
  }
}

// The MobileNetV2 config with its ranges cut to 40 test frames and 2 calibration sets: the whole
// grid runs, and the table says what was tested.
TEST(NordlandConfig, MobileNetV2RunsEndToEndOnASubset) {
  VPRFILTER_REQUIRE_SHARED("data/Nordland_64x32/summer");
  VPRFILTER_REQUIRE_SHARED("models/mobilenet_v2_1.0_224/mobilenet_v2_1.0_224_quant.onnx");
  testing::TempDir tmp;
  nlohmann::json config =
      ReadJsonObject((kConfigs / "nordland_mobilenetv2.json").string(), "config");
  config["model"] = (kConfigs / config["model"].get<std::string>()).lexically_normal().string();
  config["test_queries"] = "176:215";
  config["test_references"] = "176:215";
  config["calibration"]["queries"] = "121:122";
  config["extraction_layers"] = {"MobilenetV2/Conv_1/Relu6"};
  config["filter_layers"] = {"MobilenetV2/expanded_conv_2/add"};
  config["calibration_counts"] = {1, 2};
  config.erase("baselines");  // other models: slow here
  config["sequence"] = nlohmann::json::array({nlohmann::json::object()});  // SeqSLAM defaults
  const std::string path = (tmp / "nordland_subset.json").string();
  std::ofstream(path) << config.dump(2);
  ExperimentOptions options;
  options.out_dir = (tmp / "out").string();
  options.cache.dir = (tmp / "cache").string();
  const ExperimentResult result = RunExperiment(ReadExperimentConfig(path), options);
  EXPECT_EQ(result.test_set.excluded_dark.size(), 15u);  // the tunnel 187..201
  // none, early, random, 1 set, 2 sets, each followed by its SeqSLAM twin
  ASSERT_EQ(result.rows.size(), 10u);
  for (const ExperimentRow& row : result.rows) {
    // Twins evaluate the test queries with a whole centred sequence (not 176..180, 211..215).
    EXPECT_EQ(row.metrics.value("num_queries", 0), row.sequence ? 15 : 25)
        << ConfigurationName(row);
    EXPECT_EQ(row.metrics.value("num_references", 0), 40);
    const double f1 = row.metrics.value("max_f1_paper", -1.0);
    EXPECT_GE(f1, 0.0);
    EXPECT_LE(f1, 1.0);
  }
  EXPECT_EQ(result.rows[2].calibration_sets, 2);
  EXPECT_GT(result.rows[2].maps_removed, 0);
  EXPECT_EQ(ConfigurationName(result.rows[3]), "early MobilenetV2/expanded_conv_2/add + SeqSLAM");
  const nlohmann::json written = ReadJsonObject((tmp / "out" / "results.json").string(), "results");
  EXPECT_EQ(written["test_set"]["excluded_dark"].size(), 15u);
}

}  // namespace
}  // namespace vprfilter
