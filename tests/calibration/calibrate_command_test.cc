// `vprfilter calibrate` end to end on a small network: the filter file, resume equivalence, and
// bad input (clear message, non-zero exit, no output file).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "test_support.h"
#include "vprfilter/core/json_file.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using ::testing::HasSubstr;

constexpr const char* kPrototxt = R"(name: "tiny"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 35
input_dim: 35
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
        convolution_param { num_output: 16 kernel_size: 3 } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
layer { name: "pool1" type: "Pooling" bottom: "conv1" top: "pool1"
        pooling_param { pool: MAX kernel_size: 3 stride: 2 } }
layer { name: "norm1" type: "LRN" bottom: "pool1" top: "norm1" lrn_param { local_size: 5 } }
layer { name: "conv2" type: "Convolution" bottom: "norm1" top: "conv2"
        convolution_param { num_output: 12 kernel_size: 3 pad: 1 } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
)";

class CalibrateCommand : public ::testing::Test {
 protected:
  void SetUp() override {
    const testing::TinyModelFiles files = testing::WriteRandomCaffeModel(tmp_.path(), kPrototxt, 5);
    model_ = "--model " + files.prototxt + " --weights " + files.weights;
    for (const char* folder : {"query", "reference"}) {
      fs::create_directory(tmp_ / folder);
      for (int i = 0; i < 14; ++i) {
        cv::Mat image(30, 40, CV_8UC3);
        cv::theRNG().state = 100 * i + (folder[0] == 'q' ? 1 : 2);
        cv::randu(image, cv::Scalar::all(0), cv::Scalar::all(255));
        cv::imwrite((tmp_ / folder / ("img" + std::to_string(i) + ".png")).string(), image);
      }
    }
  }
  std::string Calibrate(const std::string& out, const std::string& extra = "") const {
    return "calibrate " + model_ + " --filter-layer relu1 --extract-layer relu2 --query " +
           (tmp_ / "query").string() + " --reference " + (tmp_ / "reference").string() +
           " --calib 1:3:10 --hard-offset 3 --negatives 2 --batch-size 2 --quiet --out " + out +
           " " + extra;
  }
  testing::CommandResult Run(const std::string& args) const {
    return testing::RunCommand(std::string(VPRFILTER_CLI) + " " + args);
  }

  testing::TempDir tmp_;
  std::string model_;
};

// Everything but wall times.
json WithoutTimings(json doc) {
  doc.erase("timings");
  for (auto& set : doc["sets"]) {
    set.erase("seconds");
    set.erase("validation_seconds");
  }
  if (doc.contains("joint")) doc["joint"].erase("seconds");
  return doc;
}

TEST_F(CalibrateCommand, WritesTheFilterFile) {
  const std::string out = (tmp_ / "filter.json").string();
  const auto r = Run(Calibrate(out, "--plots " + (tmp_ / "plots").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const json doc = ReadJsonObject(out, "filter");
  EXPECT_EQ(doc["filter_layer"], "relu1");
  EXPECT_EQ(doc["extract_layer"], "relu2");
  EXPECT_EQ(doc["channels"], 16);
  EXPECT_EQ(doc["votes"].size(), 16u);
  ASSERT_EQ(doc["sets"].size(), 4u);  // queries 1, 4, 7, 10
  EXPECT_EQ(doc["sets"][1]["indices"][0], 4);
  EXPECT_EQ(doc["sets"][1]["indices"].size(), 5u);  // query, reference, 3 negatives
  EXPECT_EQ(doc["sets"][0]["curve"].size(), 4u);    // floor(0.5 * 16) / 2
  EXPECT_TRUE(doc["model"]["files"][1]["sha256"].is_string());
  EXPECT_EQ(doc["options"]["strategy"], "incremental");
  // The paper's modes are not recorded, so filters of earlier runs still match.
  for (const char* key : {"objective", "search", "screen", "aggregate", "cut"}) {
    EXPECT_FALSE(doc["options"].contains(key)) << key;
  }
  EXPECT_FALSE(doc.contains("joint"));
  EXPECT_FALSE(doc["sets"][0].contains("removal_order"));
  EXPECT_TRUE(doc.contains("tool_version"));
  // The final filter is the 0.66 vote rule over the sets' selections.
  std::vector<int64_t> expected;
  for (int64_t c = 0; c < 16; ++c) {
    if (doc["votes"][c].get<int64_t>() > 0.66 * 4) expected.push_back(c);
  }
  EXPECT_EQ(doc["removed_channels"].get<std::vector<int64_t>>(), expected);
  EXPECT_FALSE(fs::exists(out + ".checkpoint.json"));
  EXPECT_TRUE(fs::exists(tmp_ / "plots" / "votes.png"));
  EXPECT_TRUE(fs::exists(tmp_ / "plots" / "set_003.png"));

  // The filter is usable by describe for the same model.
  const auto d = Run("describe " + model_ + " --layer relu2 --images " + (tmp_ / "query").string() +
                     " --filter " + out + " --quiet --out " + (tmp_ / "q.npy").string());
  EXPECT_EQ(d.exit_code, 0) << d.output;
}

TEST_F(CalibrateCommand, ResumeGivesTheIdenticalFilter) {
  const std::string full = (tmp_ / "full.json").string();
  ASSERT_EQ(Run(Calibrate(full)).exit_code, 0);

  const std::string out = (tmp_ / "resumed.json").string();
  const auto stopped = Run(Calibrate(out, "--stop-after 2"));
  ASSERT_EQ(stopped.exit_code, 0) << stopped.output;
  EXPECT_FALSE(fs::exists(out));
  ASSERT_TRUE(fs::exists(out + ".checkpoint.json"));
  EXPECT_EQ(ReadJsonObject(out + ".checkpoint.json", "checkpoint")["sets"].size(), 2u);

  // A checkpoint is never silently overwritten.
  const auto again = Run(Calibrate(out));
  EXPECT_NE(again.exit_code, 0);
  EXPECT_THAT(again.output, HasSubstr("--resume"));

  // Resuming with other options is refused.
  const auto other = Run(Calibrate(out, "--resume --cap 0.25"));
  EXPECT_NE(other.exit_code, 0);
  EXPECT_THAT(other.output, HasSubstr("other options"));

  const auto resumed = Run(Calibrate(out, "--resume"));
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_FALSE(fs::exists(out + ".checkpoint.json"));
  EXPECT_EQ(WithoutTimings(ReadJsonObject(out, "filter")),
            WithoutTimings(ReadJsonObject(full, "filter")));
}

// The earliest index of the largest value.
size_t ArgMax(const std::vector<double>& values) {
  return std::max_element(values.begin(), values.end()) - values.begin();
}

std::vector<double> Curve(const json& set, const char* key) {
  std::vector<double> values;
  for (const json& record : set["curve"]) values.push_back(record[key].get<double>());
  return values;
}

TEST_F(CalibrateCommand, CosineObjective) {
  const std::string euclidean = (tmp_ / "euclidean.json").string();
  const std::string cosine = (tmp_ / "cosine.json").string();
  ASSERT_EQ(Run(Calibrate(euclidean)).exit_code, 0);
  const auto r = Run(Calibrate(cosine, "--objective cosine"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const json doc = ReadJsonObject(cosine, "filter");
  EXPECT_EQ(doc["options"]["objective"], "cosine");
  EXPECT_FALSE(doc["options"].contains("aggregate"));
  // Distances of unit vectors: at most 2 (sqrt 2 for these non-negative descriptors).
  for (const json& set : doc["sets"]) {
    for (double d : Curve(set, "positive_distance")) EXPECT_LE(d, std::sqrt(2.0) + 1e-9);
    for (double d : Curve(set, "negative_distance")) EXPECT_LE(d, std::sqrt(2.0) + 1e-9);
  }
  EXPECT_NE(Curve(doc["sets"][0], "objective"),
            Curve(ReadJsonObject(euclidean, "filter")["sets"][0], "objective"));
}

TEST_F(CalibrateCommand, ScreenedSearch) {
  const std::string exact = (tmp_ / "exact.json").string();
  const std::string all = (tmp_ / "all.json").string();
  const std::string few = (tmp_ / "few.json").string();
  ASSERT_EQ(Run(Calibrate(exact)).exit_code, 0);
  // Screening all 16 maps is the exact search; 4 of them is another search, recorded as such.
  const auto r = Run(Calibrate(all, "--search screened --screen 16"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("(incremental, screened 16)"));
  ASSERT_EQ(Run(Calibrate(few, "--search screened --screen 4")).exit_code, 0);
  const json e = ReadJsonObject(exact, "filter"), a = ReadJsonObject(all, "filter");
  const json f = ReadJsonObject(few, "filter");
  EXPECT_EQ(a["options"]["search"], "screened");
  EXPECT_EQ(a["options"]["screen"], 16);
  EXPECT_EQ(f["options"]["screen"], 4);
  EXPECT_EQ(a["removed_channels"], e["removed_channels"]);
  for (size_t i = 0; i < e["sets"].size(); ++i) {
    EXPECT_EQ(a["sets"][i]["selected_channels"], e["sets"][i]["selected_channels"]);
    for (const json& it : f["sets"][i]["curve"]) {
      for (const json& rank : it["screen_ranks"]) EXPECT_LT(rank.get<int64_t>(), 4);
    }
    EXPECT_FALSE(e["sets"][i]["curve"][0].contains("screen_ranks"));
  }
}

TEST_F(CalibrateCommand, JointAggregation) {
  const std::string out = (tmp_ / "joint.json").string();
  const auto r = Run(Calibrate(out, "--aggregate joint --plots " + (tmp_ / "plots").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const json doc = ReadJsonObject(out, "filter");
  EXPECT_EQ(doc["options"]["aggregate"], "joint");
  const json& joint = doc["joint"];
  ASSERT_EQ(joint["curve"].size(), 4u);
  EXPECT_EQ(joint["removal_order"].size(), 8u);
  // The joint selection is the filter; every set "votes" for it.
  std::vector<int64_t> selected = joint["selected_channels"].get<std::vector<int64_t>>();
  std::sort(selected.begin(), selected.end());
  EXPECT_EQ(doc["removed_channels"].get<std::vector<int64_t>>(), selected);
  for (int64_t c = 0; c < 16; ++c) {
    const bool removed = std::binary_search(selected.begin(), selected.end(), c);
    EXPECT_EQ(doc["votes"][c], removed ? 4 : 0) << c;
  }
  // The joint curve is the sum of the per-set curves along the joint removal order.
  for (size_t k = 0; k < 4; ++k) {
    double sum = 0;
    for (const json& set : doc["sets"]) {
      EXPECT_EQ(set["selected_channels"], joint["selected_channels"]);
      EXPECT_FALSE(set.contains("removal_order"));
      sum += set["curve"][k]["objective"].get<double>();
    }
    EXPECT_NEAR(joint["curve"][k]["objective"].get<double>(), sum, 1e-9 * std::max(1.0, sum));
  }
  EXPECT_EQ(joint["best_iteration"], ArgMax(Curve(joint, "objective")));
  EXPECT_TRUE(fs::exists(tmp_ / "plots" / "set_003.png"));
  EXPECT_FALSE(fs::exists(out + ".checkpoint.json"));
}

TEST_F(CalibrateCommand, ValidatedCut) {
  const std::string out = (tmp_ / "validated.json").string();
  const auto r = Run(Calibrate(out, "--cut validated"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const json doc = ReadJsonObject(out, "filter");
  EXPECT_EQ(doc["options"]["cut"], "validated");
  EXPECT_TRUE(doc["timings"].contains("validation_seconds"));
  for (const json& set : doc["sets"]) {
    const std::vector<double> validation = Curve(set, "validation_objective");
    ASSERT_EQ(validation.size(), 4u);
    EXPECT_EQ(set["own_best_iteration"], ArgMax(Curve(set, "objective")));
    const size_t best = ArgMax(validation);
    EXPECT_EQ(set["best_iteration"], best);
    const std::vector<int64_t> order = set["removal_order"].get<std::vector<int64_t>>();
    ASSERT_EQ(order.size(), 8u);
    EXPECT_EQ(set["selected_channels"].get<std::vector<int64_t>>(),
              std::vector<int64_t>(order.begin(), order.begin() + 2 * (best + 1)));
  }
}

// --method soft: the weights, the soft record with its validation and training curves, the
// soft-hard file, the same file when repeated, the filter usable by describe, and the options
// that do not apply named.
TEST_F(CalibrateCommand, SoftFilter) {
  const std::string out = (tmp_ / "soft.json").string(), hard = (tmp_ / "hard.json").string();
  const std::string soft =
      "--method soft --step-sizes 0.2 0.5 --penalties 0 0.1 --max-steps 4 "
      "--validation-interval 2 --cap 0.25";
  const auto r = Run(Calibrate(out, soft + " --hard-out " + hard));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const json doc = ReadJsonObject(out, "filter");
  EXPECT_EQ(doc["removed_channels"].size(), 0u);
  ASSERT_EQ(doc["channel_weights"].size(), 16u);
  for (const json& w : doc["channel_weights"]) {
    EXPECT_GT(w.get<double>(), 0);
    EXPECT_LT(w.get<double>(), 1);
  }
  const json& record = doc["soft"];
  EXPECT_EQ(record["penalty_kind"], "l1");
  EXPECT_EQ(record["folds"], 4);  // 4 sets: leave-one-set-out
  EXPECT_EQ(record["validation"].size(), 4u);
  EXPECT_EQ(record["validation"][0]["steps"], json({0, 2, 4}));
  EXPECT_EQ(record["curve"].size(), record["steps"].get<size_t>() + 1);
  EXPECT_EQ(record["sets"].size(), 4u);
  EXPECT_EQ(doc["options"]["method"], "soft");
  EXPECT_EQ(doc["options"]["soft"]["max_steps"], 4);
  // The soft-hard filter: the weakest maps below 0.5, at most floor(0.25 * 16).
  const json hard_doc = ReadJsonObject(hard, "filter");
  EXPECT_EQ(hard_doc["removed_channels"], record["hard_removed_channels"]);
  EXPECT_LE(hard_doc["removed_channels"].size(), 4u);
  EXPECT_FALSE(hard_doc.contains("channel_weights"));
  for (const json& c : hard_doc["removed_channels"]) {
    EXPECT_LT(doc["channel_weights"][c.get<size_t>()].get<double>(), 0.5);
  }
  // Repeated: the same weights (deterministic for a thread count).
  const std::string again = (tmp_ / "again.json").string();
  ASSERT_EQ(Run(Calibrate(again, soft)).exit_code, 0);
  EXPECT_EQ(ReadJsonObject(again, "filter")["channel_weights"], doc["channel_weights"]);
  // Both filters are usable by describe, and they describe differently from no filter.
  std::vector<std::string> described;
  for (const std::string& filter : {std::string(), out, hard}) {
    const std::string npy = (tmp_ / ("q" + std::to_string(described.size()) + ".npy")).string();
    const auto d =
        Run("describe " + model_ + " --layer relu2 --images " + (tmp_ / "query").string() +
            (filter.empty() ? "" : " --filter " + filter) + " --quiet --no-cache --out " + npy);
    ASSERT_EQ(d.exit_code, 0) << d.output;
    std::ifstream in(npy, std::ios::binary);
    described.emplace_back((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }
  EXPECT_NE(described[0], described[1]);
  // Options of the greedy search only, and a checkpoint to resume, are errors naming the flag.
  for (const std::string bad : {"--aggregate joint", "--cut validated", "--resume"}) {
    const auto e = Run(Calibrate((tmp_ / "bad.json").string(), soft + " " + bad));
    EXPECT_NE(e.exit_code, 0) << bad;
    EXPECT_THAT(e.output, HasSubstr("--method")) << bad << ": " << e.output;
    EXPECT_FALSE(fs::exists(tmp_ / "bad.json"));
  }
  const auto e = Run(Calibrate((tmp_ / "bad.json").string(), "--hard-out " + hard));
  EXPECT_NE(e.exit_code, 0);
  EXPECT_THAT(e.output, HasSubstr("--hard-out"));
  const auto steps = Run(Calibrate((tmp_ / "bad.json").string(), "--method soft --max-steps 0"));
  EXPECT_NE(steps.exit_code, 0);
  EXPECT_THAT(steps.output, HasSubstr("--max-steps must be >= 1"));
}

// Joint and validated runs resume to the identical filter, and a checkpoint is never continued
// with another objective, aggregation or cut.
TEST_F(CalibrateCommand, VariantsResumeAndCheckpointsKeepTheirModes) {
  for (const std::string mode : {"--aggregate joint", "--cut validated"}) {
    SCOPED_TRACE(mode);
    const std::string full = (tmp_ / "full.json").string();
    const std::string out = (tmp_ / "resumed.json").string();
    ASSERT_EQ(Run(Calibrate(full, mode)).exit_code, 0);
    const auto stopped = Run(Calibrate(out, mode + " --stop-after 2"));
    ASSERT_EQ(stopped.exit_code, 0) << stopped.output;
    EXPECT_THAT(stopped.output,
                HasSubstr(mode == "--aggregate joint" ? "after 2 iteration(s)" : "after 2 set(s)"));
    ASSERT_TRUE(fs::exists(out + ".checkpoint.json"));
    // Without the mode (the paper's defaults) the checkpoint is refused.
    const auto other = Run(Calibrate(out, "--resume"));
    EXPECT_NE(other.exit_code, 0);
    EXPECT_THAT(other.output, HasSubstr("other options"));
    const auto resumed = Run(Calibrate(out, mode + " --resume"));
    ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
    EXPECT_EQ(WithoutTimings(ReadJsonObject(out, "filter")),
              WithoutTimings(ReadJsonObject(full, "filter")));
    fs::remove(full);
    fs::remove(out);
  }
  const std::string out = (tmp_ / "paper.json").string();
  ASSERT_EQ(Run(Calibrate(out, "--stop-after 1")).exit_code, 0);
  for (const char* mode : {"--objective cosine", "--aggregate joint", "--cut validated"}) {
    const auto r = Run(Calibrate(out, std::string(mode) + " --resume"));
    EXPECT_NE(r.exit_code, 0) << mode;
    EXPECT_THAT(r.output, HasSubstr("other options")) << mode;
  }
  // The explicit defaults are the paper's run: it continues.
  const auto same =
      Run(Calibrate(out, "--objective euclidean --aggregate vote --cut own --resume"));
  EXPECT_EQ(same.exit_code, 0) << same.output;
}

// The library reports progress through a callback; the command prints the lines.
TEST_F(CalibrateCommand, PrintsProgressLines) {
  const std::string out = (tmp_ / "filter.json").string();
  std::string args = Calibrate(out);
  args.replace(args.find(" --quiet"), 8, "");
  args.replace(args.find("--calib 1:3:10"), 14, "--calib 1:3:4");
  const auto stopped = Run(args + " --stop-after 1");
  ASSERT_EQ(stopped.exit_code, 0) << stopped.output;
  EXPECT_THAT(stopped.output, HasSubstr("set 1/2 (query 1, reference 1): iteration in "));
  EXPECT_THAT(stopped.output, HasSubstr("[1/2] calibration sets in "));
  EXPECT_THAT(stopped.output, HasSubstr("stopped after 1 set(s) as asked; continue with --resume"));
  const auto resumed = Run(args + " --resume");
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_THAT(resumed.output, HasSubstr("resuming: 1 of 2 calibration sets done"));
  EXPECT_THAT(resumed.output, HasSubstr("set 2/2 (query 4, reference 4): iteration in "));
  EXPECT_THAT(resumed.output, HasSubstr("[2/2] calibration sets in "));
  EXPECT_THAT(Run(Calibrate((tmp_ / "quiet.json").string())).output,
              ::testing::Not(HasSubstr("iteration in")));
}

// Library errors name option fields; the command shows its flags instead.
TEST_F(CalibrateCommand, ErrorsNameTheFlags) {
  const std::string out = (tmp_ / "filter.json").string();
  const std::string args = Calibrate(out);
  const auto with = [&](const std::string& from, const std::string& to) {
    return std::string(args).replace(args.find(from), from.size(), to);
  };
  for (const auto& [changed, message] : std::vector<std::pair<std::string, std::string>>{
           {with("--batch-size 2", "--batch-size 0"), "--batch-size must be >= 1, got 0"},
           {args + " --cap 0", "--cap must be in (0, 1], got 0"},
           {args + " --vote 1.5", "--vote must be a fraction of the sets in [0, 1], got 1.5"},
           {args + " --candidates-per-pass 0", "--candidates-per-pass must be >= 1, got 0"},
           {with("--negatives 2", "--negatives -1"), "--negatives must be >= 0, got -1"},
           {with("relu2", "conv9"), "--extract-layer 'conv9' is not in the model"},
           {args + " --objective cos", "--objective 'cos': expected 'euclidean' or 'cosine'"},
           {args + " --aggregate sum", "--aggregate 'sum': expected 'vote' or 'joint'"},
           {args + " --cut loo", "--cut 'loo': expected 'own' or 'validated'"},
           {args + " --search taylor", "--search 'taylor': expected 'exact' or 'screened'"},
           {args + " --search screened --screen 1",
            "--screen must be at least --batch-size 2, got 1"},
           {args + " --cut validated --aggregate joint",
            "--cut 'validated' cuts the per-set searches of --aggregate 'vote'"},
           {with("--calib 1:3:10", "--calib 1:3:1") + " --cut validated",
            "--cut 'validated' validates each set on the other sets and needs at least 2 "
            "calibration sets, got 1"}}) {
    const auto r = Run(changed);
    EXPECT_NE(r.exit_code, 0) << changed;
    EXPECT_THAT(r.output, HasSubstr(message)) << changed;
    EXPECT_THAT(r.output, ::testing::Not(HasSubstr("Options::"))) << r.output;
  }
}

TEST_F(CalibrateCommand, BadInput) {
  const std::string out = (tmp_ / "filter.json").string();
  auto expect_error = [&](const std::string& args, const std::string& message) {
    const auto r = Run(args);
    EXPECT_NE(r.exit_code, 0) << args;
    EXPECT_THAT(r.output, HasSubstr(message)) << args;
    EXPECT_FALSE(fs::exists(out));
    EXPECT_FALSE(fs::exists(out + ".checkpoint.json"));
  };
  std::string args = Calibrate(out);
  expect_error(std::string(args).replace(args.find("relu1"), 5, "conv9"), "conv9");
  const std::string swapped =
      "calibrate " + model_ + " --filter-layer relu2 --extract-layer relu1 --query " +
      (tmp_ / "query").string() + " --reference " + (tmp_ / "reference").string() +
      " --calib 1:3:10 --hard-offset 3 " + "--out " + out;
  expect_error(swapped, "comes before");
  // A query index past the end of the folder.
  expect_error(std::string(args).replace(args.find("--calib 1:3:10"), 14, "--calib 1:3:40"),
               "query index 16 is out of range");
  // The folders are too short for a hard negative 30 frames away.
  expect_error(std::string(args).replace(args.find("--hard-offset 3"), 15, "--hard-offset 30"),
               "30");
  const std::string sets = (tmp_ / "sets.csv").string();
  std::ofstream(sets) << "1,1,5,9\n2,2,x\n";
  expect_error(std::string(args).replace(args.find("--calib 1:3:10"), 14, "--sets " + sets),
               "sets.csv");
}

}  // namespace
}  // namespace vprfilter
