// End-to-end tests of the calibration side commands of `vprfilter`: import-filter, random-filter,
// and describe's model identity check (--force).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "test_support.h"
#include "vprfilter/filtering/feature_map_filter.h"
#include "vprfilter/model/model_identity.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr const char* kNordlandMat =
    "data/reference_files/Nordland_Exp1_finalMaps_filtLayer_7_extractLayer_15.mat";

using Result = testing::CommandResult;

Result RunCli(const std::string& args) {
  return testing::RunCommand(std::string(VPRFILTER_CLI) + " " + args);
}

TEST(CalibrationCliTest, HelpForEveryCommand) {
  for (const char* command : {"import-filter", "random-filter", "describe"}) {
    const Result r = RunCli(std::string(command) + " --help");
    EXPECT_EQ(r.exit_code, 0) << command;
  }
  EXPECT_THAT(RunCli("describe --help").output, HasSubstr("--force"));
  EXPECT_THAT(RunCli("random-filter --help").output, HasSubstr("--channels"));
}

TEST(CalibrationCliTest, ImportTheAuthorsFilterThenMakeItsRandomControl) {
  VPRFILTER_REQUIRE_SHARED(kNordlandMat);
  testing::TempDir dir;
  const std::string imported = (dir / "nordland.json").string();
  const std::string mat = (testing::SharedDirIfPresent() / kNordlandMat).string();
  Result r = RunCli("import-filter --mat " + mat + " --out " + imported);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("64 of 256 maps"));
  const FeatureMapFilter filter = ReadFeatureMapFilter(imported);
  EXPECT_EQ(filter.removed_channels.size(), 64u);

  const std::string control = (dir / "random.json").string();
  r = RunCli("random-filter --like " + imported + " --seed 3 --out " + control);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const FeatureMapFilter random = ReadFeatureMapFilter(control);
  EXPECT_EQ(random.filter_layer, "relu2");
  EXPECT_EQ(random.removed_channels.size(), 64u);
  EXPECT_NE(random.removed_channels, filter.removed_channels);
  EXPECT_EQ(random.extra["random_control"]["seed"], 3);
  EXPECT_EQ(random.extra["random_control"]["like"], imported);
  EXPECT_EQ(random.extra["extract_layer"], "relu5");

  // --vote is the threshold: >= 33 (i.e. > 32 = 0.64 x 50) gives 68 maps.
  r = RunCli("import-filter --mat " + mat + " --vote 0.64 --out " + imported);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ReadFeatureMapFilter(imported).removed_channels.size(), 68u);
}

TEST(CalibrationCliTest, RandomFilterNeedsTheChannelCount) {
  testing::TempDir dir;
  const std::string hand = (dir / "hand.json").string();
  std::ofstream(hand) << R"({"filter_layer": "relu2", "removed_channels": [0, 5, 7]})";
  const std::string out = (dir / "out.json").string();
  Result r = RunCli("random-filter --like " + hand + " --out " + out);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr(hand));
  EXPECT_THAT(r.output, HasSubstr("--channels N"));
  EXPECT_FALSE(fs::exists(out));
  r = RunCli("random-filter --like " + hand + " --channels 16 --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ReadFeatureMapFilter(out).removed_channels.size(), 3u);
}

TEST(CalibrationCliTest, CorruptFiles) {
  testing::TempDir dir;
  const std::string broken = (dir / "broken.json").string();
  std::ofstream(broken) << R"({"filter_layer": "relu2", "removed_channels": [0, )";
  const std::string out = (dir / "out.json").string();
  Result r = RunCli("random-filter --like " + broken + " --out " + out);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr(broken));
  const std::string not_mat = (dir / "x.mat").string();
  std::ofstream(not_mat) << "garbage";
  r = RunCli("import-filter --mat " + not_mat + " --out " + out);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr(not_mat));
  EXPECT_FALSE(fs::exists(out));
}

constexpr const char* kPrototxt = R"(name: "tiny"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 32
input_dim: 32
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
        convolution_param { num_output: 8 kernel_size: 3 stride: 2 } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
)";

TEST(CalibrationCliTest, DescribeRefusesAFilterForOtherWeightsUnlessForced) {
  testing::TempDir dir;
  std::string prototxt, weights[2];
  for (int i = 0; i < 2; ++i) {  // the same network with two different random weights
    fs::create_directory(dir / ("w" + std::to_string(i)));
    const testing::TinyModelFiles files =
        testing::WriteRandomCaffeModel(dir / ("w" + std::to_string(i)), kPrototxt, 10 + i);
    prototxt = files.prototxt;
    weights[i] = files.weights;
  }
  const fs::path images = dir / "images";
  fs::create_directory(images);
  cv::Mat image(40, 40, CV_8UC3, cv::Scalar(10, 100, 200));
  cv::imwrite((images / "a.png").string(), image);

  FeatureMapFilter filter;
  filter.filter_layer = "relu1";
  filter.removed_channels = {2};
  const ModelIdentity identity = {
      "tiny", {{"w0.caffemodel", Sha256OfFile(weights[0]), ModelFileRole::kWeights}}};
  filter.extra["model"] = ModelIdentityToJson(identity);
  const std::string filter_path = (dir / "filter.json").string();
  WriteFeatureMapFilter(filter_path, filter);

  const auto describe = [&](int which, const std::string& extra) {
    return RunCli("describe --model " + prototxt + " --weights " + weights[which] +
                  " --layer relu1 --images " + images.string() + " --out " +
                  (dir / "d.npy").string() + " --quiet --filter " + filter_path + extra);
  };
  Result r = describe(0, "");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  r = describe(1, "");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr(filter_path));
  EXPECT_THAT(r.output, HasSubstr(Sha256OfFile(weights[1])));
  EXPECT_THAT(r.output, HasSubstr("--force"));
  r = describe(1, " --force");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("warning"));
}

}  // namespace
}  // namespace vprfilter
