// End-to-end tests of the `vprfilter` executable: success paths and bad input (clear message on
// stderr, non-zero exit, no output file left behind).

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "test_support.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/network/network.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;

using Result = testing::CommandResult;

Result RunCli(const std::string& args) {
  return testing::RunCommand(std::string(VPRFILTER_CLI) + " " + args);
}

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const testing::TinyModelFiles model =
        testing::WriteRandomCaffeModel(tmp_.path(), testing::kTinyPrototxt, 3);
    prototxt_ = model.prototxt;
    weights_ = model.weights;
    images_ = tmp_ / "images";
    fs::create_directory(images_);
    for (int i : {1, 2, 10}) {
      cv::Mat image(40, 50, CV_8UC3);
      cv::theRNG().state = 1000 + i;
      cv::randu(image, cv::Scalar::all(0), cv::Scalar::all(255));
      cv::imwrite((images_ / ("Image" + std::to_string(i) + ".png")).string(), image);
    }
    out_ = (tmp_ / "out.npy").string();
  }
  std::string Model() const { return "--model " + prototxt_ + " --weights " + weights_; }
  // The output folder holds nothing but what was there before (no output, no temporary).
  void ExpectNoOutput() const {
    EXPECT_FALSE(fs::exists(out_));
    for (const auto& entry : fs::directory_iterator(tmp_.path())) {
      EXPECT_EQ(entry.path().string().find(".tmp"), std::string::npos) << entry.path();
    }
  }

  testing::TempDir tmp_;
  std::string prototxt_, weights_, out_;
  fs::path images_;
};

TEST_F(CliTest, HelpForEveryCommand) {
  for (const char* command : {"info", "describe", "evaluate", "sequence"}) {
    const Result r = RunCli(std::string(command) + " --help");
    EXPECT_EQ(r.exit_code, 0) << command;
    EXPECT_NE(r.output.find("--"), std::string::npos) << command;
  }
}

// OpenMP threads wait passively unless the user chose a policy (spinning threads collapse when
// other processes share the cores; docs/cli.md).
TEST_F(CliTest, OpenMpThreadsWaitPassivelyUnlessTheUserChose) {
  const Result unset =
      testing::RunCommand(std::string("env -u OMP_WAIT_POLICY ") + VPRFILTER_CLI + " --version");
  ASSERT_EQ(unset.exit_code, 0) << unset.output;
  EXPECT_NE(unset.output.find("OpenMP wait policy: PASSIVE"), std::string::npos) << unset.output;
  const Result chosen = testing::RunCommand(std::string("env OMP_WAIT_POLICY=ACTIVE ") +
                                            VPRFILTER_CLI + " --version");
  EXPECT_NE(chosen.output.find("OpenMP wait policy: ACTIVE"), std::string::npos) << chosen.output;
}

TEST_F(CliTest, InfoListsLayersWithShapes) {
  const Result r = RunCli("info " + prototxt_ + " --weights " + weights_);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("relu1"), std::string::npos);
  EXPECT_NE(r.output.find("8x15x15"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("6x15x15"), std::string::npos);
}

TEST_F(CliTest, DescribeWritesNpyInNaturalOrderWithProgress) {
  const Result r = RunCli("describe " + Model() + " --layer relu2 --images " + images_.string() +
                          " --out " + out_ + " --batch 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("[3/3]"), std::string::npos) << r.output;
  const Tensor d = ReadNpy(out_);
  EXPECT_EQ(d.shape(), (Shape{3, 30}));  // 5 regions x 6 channels
  // Image10 comes last (natural order): its row equals describing it alone.
  const fs::path single = tmp_ / "single";
  fs::create_directory(single);
  fs::copy_file(images_ / "Image10.png", single / "Image10.png");
  const std::string one = (tmp_ / "one.npy").string();
  ASSERT_EQ(RunCli("describe " + Model() + " --layer relu2 --images " + single.string() +
                   " --out " + one + " --quiet")
                .exit_code,
            0);
  const Tensor d10 = ReadNpy(one);
  for (int k = 0; k < 30; ++k) EXPECT_NEAR(d.data()[2 * 30 + k], d10.data()[k], 1e-5);
}

TEST_F(CliTest, PrecisionBf16DescribesCloseToF32) {
  const Result bad = RunCli("describe " + Model() + " --layer relu2 --images " + images_.string() +
                            " --out " + out_ + " --precision fp16");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("--precision"), std::string::npos) << bad.output;
  if (!CpuSupportsBFloat16()) GTEST_SKIP() << "this CPU has no native bf16 products";
  const std::string bf16 = (tmp_ / "bf16.npy").string();
  for (const auto& [precision, out] : {std::pair{"f32", out_}, std::pair{"bf16", bf16}}) {
    const Result r = RunCli("describe " + Model() + " --layer relu2 --images " + images_.string() +
                            " --out " + out + " --no-cache --quiet --precision " + precision);
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  const Tensor a = ReadNpy(out_), b = ReadNpy(bf16);
  ASSERT_EQ(a.shape(), b.shape());
  // Within 2e-2 of the largest f32 value (bf16 keeps 8 significant bits), and not identical.
  float scale = 0, worst = 0;
  for (int64_t i = 0; i < a.size(); ++i) {
    scale = std::max(scale, std::abs(a.data()[i]));
    worst = std::max(worst, std::abs(a.data()[i] - b.data()[i]));
  }
  EXPECT_LE(worst, 2e-2f * scale);
  EXPECT_GT(worst, 0.0f);
}

TEST_F(CliTest, FilterZeroesChannels) {
  const std::string filter = (tmp_ / "filter.json").string();
  std::ofstream(filter) << R"({"filter_layer": "relu2", "removed_channels": [0, 5]})";
  const Result r = RunCli("describe " + Model() + " --layer relu2 --images " + images_.string() +
                          " --out " + out_ + " --filter " + filter + " --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(r.output.empty()) << r.output;
  const Tensor d = ReadNpy(out_);
  for (int64_t i = 0; i < d.dim(0); ++i) {
    for (int64_t k = 0; k < 5; ++k) {
      EXPECT_EQ(d.data()[i * 30 + k], 0.0f);       // channel 0
      EXPECT_EQ(d.data()[i * 30 + 25 + k], 0.0f);  // channel 5
    }
  }
}

TEST_F(CliTest, FilterChannelOutOfRange) {
  const std::string filter = (tmp_ / "filter.json").string();
  std::ofstream(filter) << R"({"filter_layer": "relu2", "removed_channels": [6]})";
  const Result r = RunCli("describe " + Model() + " --layer relu2 --images " + images_.string() +
                          " --out " + out_ + " --filter " + filter);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("6"), std::string::npos) << r.output;
  ExpectNoOutput();
}

TEST_F(CliTest, MissingModelFile) {
  const Result r = RunCli("describe --model " + (tmp_ / "nope.onnx").string() +
                          " --layer x --images " + images_.string() + " --out " + out_);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("nope.onnx"), std::string::npos) << r.output;
  ExpectNoOutput();
}

TEST_F(CliTest, TruncatedCaffemodel) {
  const auto size = fs::file_size(weights_);
  fs::resize_file(weights_, size / 2);
  const Result r = RunCli("describe " + Model() + " --layer relu2 --images " + images_.string() +
                          " --out " + out_);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("tiny.caffemodel"), std::string::npos) << r.output;
  ExpectNoOutput();
}

TEST_F(CliTest, LayerNotInModel) {
  const Result r = RunCli("describe " + Model() + " --layer fc9 --images " + images_.string() +
                          " --out " + out_);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("'fc9'"), std::string::npos) << r.output;
  ExpectNoOutput();
}

TEST_F(CliTest, UnsupportedLayerType) {
  std::ofstream(prototxt_, std::ios::app)
      << R"(layer { name: "up" type: "Deconvolution" bottom: "conv2" top: "up" })";
  const Result r = RunCli("info " + prototxt_ + " --weights " + weights_);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("up"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("Deconvolution"), std::string::npos) << r.output;
}

TEST_F(CliTest, UndecodableImage) {
  std::ofstream(images_ / "Image3.jpg") << "this is not a JPEG";
  const Result r = RunCli("describe " + Model() + " --layer relu2 --images " + images_.string() +
                          " --out " + out_);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("Image3.jpg"), std::string::npos) << r.output;
  ExpectNoOutput();
}

TEST_F(CliTest, EmptyFolder) {
  const fs::path empty = tmp_ / "empty";
  fs::create_directory(empty);
  const Result r = RunCli("describe " + Model() + " --layer relu2 --images " + empty.string() +
                          " --out " + out_);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find(empty.string()), std::string::npos) << r.output;
  ExpectNoOutput();
}

TEST_F(CliTest, ExistingOutputSurvivesAFailedRun) {
  std::ofstream(out_) << "previous result";
  std::ofstream(images_ / "Image3.jpg") << "garbage";
  const Result r = RunCli("describe " + Model() + " --layer relu2 --images " + images_.string() +
                          " --out " + out_);
  EXPECT_NE(r.exit_code, 0);
  std::ifstream in(out_);
  std::string content((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(content, "previous result");
}

TEST_F(CliTest, EvaluatePrintsRecall) {
  ASSERT_EQ(RunCli("describe " + Model() + " --layer relu2 --images " + images_.string() +
                   " --out " + out_ + " --quiet")
                .exit_code,
            0);
  const Result r =
      RunCli("evaluate --query-desc " + out_ + " --reference-desc " + out_ + " --gt-tolerance 0");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("recall_at_1  1.0000"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace vprfilter
