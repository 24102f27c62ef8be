// End-to-end tests of `vprfilter match` and `vprfilter evaluate`: output files and their shapes,
// the query subset, ground-truth errors, and that bad input leaves no output folder behind.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "test_support.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/descriptors/pixel_descriptor.h"
#include "vprfilter/matching/distance.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using Result = testing::CommandResult;

Result RunCli(const std::string& args) {
  return testing::RunCommand(std::string(VPRFILTER_CLI) + " " + args);
}

std::vector<std::string> ReadLines(const fs::path& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

nlohmann::json ReadJson(const fs::path& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

constexpr const char* kMetricKeys[] = {"max_f1_paper",   "max_f1_paper_fixed_thresholds",
                                       "f1_floor",       "f1_from_recall_at_1",
                                       "recall_at_1",    "recall_at_5",
                                       "recall_at_10",   "recall_at_20",
                                       "auprc",          "recall_at_100_precision",
                                       "max_f1_standard"};

class MatchEvaluateTest : public ::testing::Test {
 protected:
  static constexpr int kImages = 6;
  void SetUp() override {
    const testing::TinyModelFiles model =
        testing::WriteRandomCaffeModel(tmp_.path(), testing::kTinyPrototxt, 3);
    prototxt_ = model.prototxt;
    weights_ = model.weights;
    // Queries are the references with a little noise: each query's true place is its own index.
    for (const char* folder : {"ref", "query"}) fs::create_directory(tmp_ / folder);
    for (int i = 0; i < kImages; ++i) {
      cv::Mat image(40, 50, CV_8UC3);
      cv::theRNG().state = 1000 + i;
      cv::randu(image, cv::Scalar::all(0), cv::Scalar::all(255));
      const std::string name = "img" + std::to_string(i) + ".png";
      cv::imwrite((tmp_ / "ref" / name).string(), image);
      cv::Mat noise(image.size(), image.type());
      cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(20));
      cv::imwrite((tmp_ / "query" / name).string(), image + noise);
    }
    out_ = tmp_ / "out";
  }
  std::string Match(const std::string& extra) const {
    return "match --model " + prototxt_ + " --weights " + weights_ + " --layer relu2 --reference " +
           (tmp_ / "ref").string() + " --query " + (tmp_ / "query").string() + " --out " +
           out_.string() + " --no-cache --quiet " + extra;
  }
  void ExpectNoOutput() const { EXPECT_FALSE(fs::exists(out_)) << out_; }

  testing::TempDir tmp_;
  std::string prototxt_, weights_;
  fs::path out_;
};

TEST_F(MatchEvaluateTest, MatchWritesAllOutputsWithHeaders) {
  const Result r = RunCli(Match("--gt-tolerance 0 --top 3"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ReadNpy((out_ / "distances.npy").string()).shape(), (Shape{kImages, kImages}));
  const auto matches = ReadLines(out_ / "matches.csv");
  ASSERT_EQ(matches.size(), kImages + 1u);
  EXPECT_EQ(matches[0], "query,best_reference,distance,quality,correct,top");
  EXPECT_EQ(matches[1].rfind("0,0,", 0), 0u) << matches[1];
  std::string last_field = matches[1].substr(matches[1].rfind(',') + 1);
  std::istringstream top(last_field);
  int count = 0;
  for (int v; top >> v;) ++count;
  EXPECT_EQ(count, 3);
  EXPECT_EQ(ReadLines(out_ / "pr_paper.csv").at(0), "threshold,precision,recall,tp,fp,fn");
  EXPECT_EQ(ReadLines(out_ / "pr_standard.csv").at(0), "threshold,precision,recall,tp,fp,fn");
  const nlohmann::json summary = ReadJson(out_ / "summary.json");
  for (const char* key : kMetricKeys) EXPECT_TRUE(summary.contains(key)) << key;
  EXPECT_EQ(summary["protocol"]["window"], 0);
  EXPECT_EQ(summary["protocol"]["ground_truth"]["source"], "frame_tolerance");
  EXPECT_EQ(summary["num_queries"], kImages);
}

TEST_F(MatchEvaluateTest, MatchWithoutGroundTruthAndTopOnly) {
  const Result r = RunCli(Match("--top-only"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_FALSE(fs::exists(out_ / "distances.npy"));
  EXPECT_EQ(ReadLines(out_ / "matches.csv").at(0), "query,best_reference,distance,quality,top");
  EXPECT_TRUE(fs::exists(out_ / "summary.json"));
}

TEST_F(MatchEvaluateTest, QuerySubsetKeepsOrderAndOriginalIndices) {
  const Result r = RunCli(Match("--gt-tolerance 1 --queries 1:2:5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ReadNpy((out_ / "distances.npy").string()).shape(), (Shape{3, kImages}));
  const auto lines = ReadLines(out_ / "matches.csv");
  ASSERT_EQ(lines.size(), 4u);
  EXPECT_EQ(lines[1].substr(0, 2), "1,");
  EXPECT_EQ(lines[2].substr(0, 2), "3,");
  EXPECT_EQ(lines[3].substr(0, 2), "5,");
  const nlohmann::json summary = ReadJson(out_ / "summary.json");
  EXPECT_EQ(summary["protocol"]["query_indices"], nlohmann::json({1, 3, 5}));
  EXPECT_EQ(summary["num_queries"], 3);
}

// --sequence: the sequence matches of the same distance matrix, evaluated into OUT/sequence/,
// equal to `vprfilter sequence` on the distances.npy the run wrote.
TEST_F(MatchEvaluateTest, MatchWithSequenceEqualsTheSequenceCommand) {
  const std::string flags = " --ds 2 --uniqueness-window 2 --contrast-window 2";
  const Result r = RunCli(Match("--gt-tolerance 1 --sequence" + flags));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("sequence matching (original placement, ds 2): 4 of 6"),
            std::string::npos)
      << r.output;
  const auto lines = ReadLines(out_ / "sequence" / "matches.csv");
  ASSERT_EQ(lines.size(), 5u);  // queries 1..4: 0 and 5 have no sequence around them
  EXPECT_EQ(lines[1].rfind("1,", 0), 0u) << lines[1];
  const nlohmann::json s = ReadJson(out_ / "sequence" / "summary.json");
  EXPECT_EQ(s["protocol"]["mode"], "sequence");
  EXPECT_EQ(s["protocol"]["sequence"]["queries_without_sequence_match"], nlohmann::json({0, 5}));
  EXPECT_EQ(s["protocol"]["sources"]["layer"], "relu2");
  EXPECT_EQ(ReadJson(out_ / "summary.json")["num_queries"], kImages);  // single frames unchanged
  const fs::path direct = tmp_ / "direct";
  const Result d = RunCli("sequence --distances " + (out_ / "distances.npy").string() +
                          " --gt-tolerance 1 --out " + direct.string() + flags);
  ASSERT_EQ(d.exit_code, 0) << d.output;
  EXPECT_EQ(ReadLines(direct / "matches.csv"), lines);
  const nlohmann::json sd = ReadJson(direct / "summary.json");
  for (const char* key : kMetricKeys) EXPECT_EQ(sd[key], s[key]) << key;
}

TEST_F(MatchEvaluateTest, SequenceFlagsNeedSequenceAndTheFullMatrix) {
  Result r = RunCli(Match("--ds 4"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--ds applies to sequence matching: add --sequence"), std::string::npos)
      << r.output;
  r = RunCli(Match("--sequence --ds 2 --top-only"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--sequence needs the full distance matrix: --top-only must be off"),
            std::string::npos)
      << r.output;
  r = RunCli(Match("--sequence --queries 0:2:4"));
  EXPECT_NE(r.output.find("--sequence needs consecutive query frames"), std::string::npos)
      << r.output;
  r = RunCli(Match("--sequence"));  // ds 10 needs 11 frames
  EXPECT_NE(r.output.find("--ds = 10 is longer than the traverse"), std::string::npos) << r.output;
  ExpectNoOutput();
}

TEST_F(MatchEvaluateTest, GroundTruthShapeMismatchIsAnError) {
  WriteNpy((tmp_ / "gt.npy").string(), Tensor({kImages - 1, kImages}, 1.0f));
  const Result r = RunCli(Match("--gt-npy " + (tmp_ / "gt.npy").string()));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("gt.npy"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("5 references x 6 queries"), std::string::npos) << r.output;
  ExpectNoOutput();
}

TEST_F(MatchEvaluateTest, QueriesWithoutMatchAreReported) {
  const std::string csv = (tmp_ / "gt.csv").string();
  std::ofstream(csv) << "query,reference\n0,0\n1,1\n3,3\n4,4\n";  // queries 2 and 5: none
  const Result r = RunCli(Match("--gt-csv " + csv + " --window 0"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("2 of 6 queries have no true match (query 2 5)"), std::string::npos)
      << r.output;
  const nlohmann::json summary = ReadJson(out_ / "summary.json");
  EXPECT_EQ(summary["num_queries_without_match"], 2);
  EXPECT_EQ(summary["queries_without_match"], nlohmann::json({2, 5}));
  EXPECT_EQ(summary["num_queries"], 6);  // kept in, not dropped
}

TEST_F(MatchEvaluateTest, EvaluateFromDescriptorsEqualsEvaluateFromDistances) {
  const std::string model = "--model " + prototxt_ + " --weights " + weights_ + " --layer relu2";
  const std::string q = (tmp_ / "q.npy").string(), ref = (tmp_ / "r.npy").string();
  ASSERT_EQ(RunCli("describe " + model + " --images " + (tmp_ / "query").string() + " --out " + q +
                   " --quiet")
                .exit_code,
            0);
  ASSERT_EQ(RunCli("describe " + model + " --images " + (tmp_ / "ref").string() + " --out " + ref +
                   " --quiet")
                .exit_code,
            0);
  ASSERT_EQ(RunCli(Match("--gt-tolerance 1")).exit_code, 0);
  const fs::path a = tmp_ / "a", b = tmp_ / "b";
  const Result ra = RunCli("evaluate --distances " + (out_ / "distances.npy").string() +
                           " --gt-tolerance 1 --out " + a.string());
  ASSERT_EQ(ra.exit_code, 0) << ra.output;
  const Result rb = RunCli("evaluate --query-desc " + q + " --reference-desc " + ref +
                           " --gt-tolerance 1 --out " + b.string());
  ASSERT_EQ(rb.exit_code, 0) << rb.output;
  const nlohmann::json sa = ReadJson(a / "summary.json"), sb = ReadJson(b / "summary.json");
  const nlohmann::json sm = ReadJson(out_ / "summary.json");
  for (const char* key : kMetricKeys) {
    if (sa[key].is_null()) {
      EXPECT_TRUE(sb[key].is_null()) << key;
      continue;
    }
    EXPECT_NEAR(sa[key].get<double>(), sb[key].get<double>(), 1e-6) << key;
    EXPECT_NEAR(sa[key].get<double>(), sm[key].get<double>(), 1e-6) << key;
  }
  EXPECT_EQ(ReadLines(a / "pr_paper.csv").size(), ReadLines(b / "pr_paper.csv").size());
}

TEST_F(MatchEvaluateTest, EvaluateKeepsFrameToleranceWithoutOut) {
  ASSERT_EQ(RunCli(Match("")).exit_code, 0);
  const Result r =
      RunCli("evaluate --distances " + (out_ / "distances.npy").string() + " --gt-tolerance 0");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("recall_at_1 "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("max F1"), std::string::npos) << r.output;
}

TEST_F(MatchEvaluateTest, BadFlagsFailAndWriteNothing) {
  WriteNpy((tmp_ / "d.npy").string(), Tensor({3, 4}, 0.5f));
  const std::string d = " --out " + out_.string();
  for (const std::string& args : std::vector<std::string>{
           "evaluate --distances " + (tmp_ / "d.npy").string() + d,  // no ground truth
           "evaluate --distances " + (tmp_ / "d.npy").string() + " --query-desc x.npy" +
               " --gt-tolerance 0" + d,
           "evaluate --distances " + (tmp_ / "d.npy").string() + " --gt-tolerance 0 --gt-npy x" + d,
           "evaluate --distances " + (tmp_ / "d.npy").string() + " --gt-tolerance 0 --queries 2:9" +
               d,
           "evaluate --distances " + (tmp_ / "d.npy").string() + " --gt-tolerance 0 --window -1" +
               d,
           "evaluate --distances " + (tmp_ / "missing.npy").string() + " --gt-tolerance 0" + d,
           "evaluate --distances " + (tmp_ / "d.npy").string() + " --gt-gps a.csv b.csv" + d,
           Match("--top 0"),
           Match("--queries 4:1"),
           Match("--gt-tolerance 0 --queries 0:6"),
           "match --model " + prototxt_ + " --weights " + weights_ + " --layer nope --reference " +
               (tmp_ / "ref").string() + " --query " + (tmp_ / "query").string() + d,
       }) {
    const Result r = RunCli(args);
    EXPECT_NE(r.exit_code, 0) << args << "\n" << r.output;
    // Our errors say "error: ..."; CLI11's name the flag.
    EXPECT_TRUE(r.output.find("error") != std::string::npos ||
                r.output.find("--") != std::string::npos)
        << args << "\n"
        << r.output;
    ExpectNoOutput();
  }
}

// --descriptor seqslam-pixels: no model; SAD distances of the library's pixel descriptors, the
// same metrics from describe + evaluate --distance sad, and the protocol names both.
TEST_F(MatchEvaluateTest, SeqSlamPixelsNeedNoModelAndUseSad) {
  const std::string folders = " --reference " + (tmp_ / "ref").string() + " --query " +
                              (tmp_ / "query").string() + " --quiet ";
  const Result r = RunCli("match --descriptor seqslam-pixels" + folders +
                          "--gt-tolerance 1 --out " + out_.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const Tensor refs = DescribePixelFiles(ListImages((tmp_ / "ref").string()), {});
  const Tensor queries = DescribePixelFiles(ListImages((tmp_ / "query").string()), {});
  EXPECT_EQ(refs.shape(), (Shape{kImages, 64 * 32}));
  EXPECT_EQ(ReadNpy((out_ / "distances.npy").string()).values(),
            SadDistances(queries, refs).values());
  const nlohmann::json summary = ReadJson(out_ / "summary.json");
  EXPECT_EQ(summary["protocol"]["descriptor"], "seqslam-pixels");
  EXPECT_EQ(summary["protocol"]["distance"], "sad");
  EXPECT_EQ(summary["protocol"]["pixels"],
            nlohmann::json({{"width", 64}, {"height", 32}, {"patch_size", 8}}));
  EXPECT_EQ(summary["recall_at_1"], 1.0);  // queries are their references plus a little noise

  const std::string q = (tmp_ / "q.npy").string(), ref = (tmp_ / "r.npy").string();
  for (const auto& [folder, file] : {std::pair{"query", q}, std::pair{"ref", ref}}) {
    const Result d = RunCli("describe --descriptor seqslam-pixels --images " +
                            (tmp_ / folder).string() + " --out " + file + " --quiet");
    ASSERT_EQ(d.exit_code, 0) << d.output;
  }
  EXPECT_EQ(ReadNpy(ref).values(), refs.values());
  const fs::path b = tmp_ / "b";
  const Result e = RunCli("evaluate --query-desc " + q + " --reference-desc " + ref +
                          " --distance sad --gt-tolerance 1 --out " + b.string());
  ASSERT_EQ(e.exit_code, 0) << e.output;
  const nlohmann::json sb = ReadJson(b / "summary.json");
  EXPECT_EQ(sb["protocol"]["distance"], "sad");
  for (const char* key : kMetricKeys) EXPECT_EQ(sb[key], summary[key]) << key;

  // Smaller pixels and patches are options; the default descriptor stays the CNN one.
  const Result small = RunCli("match --descriptor seqslam-pixels --pixel-size 16x8 --patch-size 4" +
                              folders + "--out " + (tmp_ / "small").string());
  ASSERT_EQ(small.exit_code, 0) << small.output;
  EXPECT_EQ(ReadJson(tmp_ / "small" / "summary.json")["protocol"]["pixels"]["patch_size"], 4);
  fs::remove_all(out_);
  ASSERT_EQ(RunCli(Match("--gt-tolerance 1")).exit_code, 0);
  const nlohmann::json cnn = ReadJson(out_ / "summary.json");
  EXPECT_EQ(cnn["protocol"]["descriptor"], "cnn");
  EXPECT_EQ(cnn["protocol"]["distance"], "cosine");
}

TEST_F(MatchEvaluateTest, SeqSlamPixelsBadFlags) {
  const std::string folders = " --reference " + (tmp_ / "ref").string() + " --query " +
                              (tmp_ / "query").string() + " --out " + out_.string();
  const std::string model = " --model " + prototxt_ + " --weights " + weights_;
  for (const auto& [args, message] : std::vector<std::pair<std::string, std::string>>{
           {"match --descriptor seqslam-pixels" + model + folders,
            "--descriptor seqslam-pixels uses no model, layer or filter, but --model is given"},
           {"match --descriptor seqslam-pixels --layer relu2" + folders, "but --layer is given"},
           {"match" + folders, "--model (the model file) is required"},
           {"match" + model + folders, "--layer (the extraction layer) is required"},
           {"match --patch-size 4" + model + " --layer relu2" + folders,
            "--pixel-size and --patch-size need --descriptor seqslam-pixels"},
           {"match --descriptor seqslam-pixels --patch-size 1" + folders,
            "--patch-size must be >= 2, got 1"},
           {"match --descriptor seqslam-pixels --pixel-size 64" + folders,
            "--pixel-size \"64\": expected WxH"},
           {"match --descriptor sift" + folders, "--descriptor"},
           {"evaluate --distances " + (tmp_ / "d.npy").string() +
                " --distance sad --gt-tolerance 0 --out " + out_.string(),
            "--distance applies to --query-desc and --reference-desc"},
       }) {
    WriteNpy((tmp_ / "d.npy").string(), Tensor({3, 4}, 0.5f));
    const Result r = RunCli(args);
    EXPECT_NE(r.exit_code, 0) << args;
    EXPECT_NE(r.output.find(message), std::string::npos) << args << "\n" << r.output;
    ExpectNoOutput();
  }
}

// The library reads the ground-truth and evaluation arguments; its errors name the fields, which
// the CLI shows as its flags.
TEST_F(MatchEvaluateTest, EvaluateErrorsNameTheFlags) {
  const std::string d = (tmp_ / "d.npy").string();
  WriteNpy(d, Tensor({3, 4}, 0.5f));
  const std::string gt_flags = "--gt-tolerance, --gt-matrix, --gt-npy, --gt-csv or --gt-gps";
  for (const auto& [args, message] : std::vector<std::pair<std::string, std::string>>{
           {"--distances " + d, "evaluating needs a ground truth: give " + gt_flags},
           {"--distances " + d + " --gt-tolerance 0 --gt-npy x.npy",
            "give one ground truth source: " + gt_flags},
           {"--distances " + d + " --gt-gps a.csv b.csv", "--gt-gps needs --radius (metres)"},
           {"--distances " + d + " --gt-tolerance 0 --radius 3", "--radius needs --gt-gps"},
           {"--distances " + d + " --gt-matrix gt.mat:",
            "--gt-matrix gt.mat:: empty variable name"},
           {"--query-desc q.npy --gt-tolerance 0", "--query-desc and --reference-desc go together"},
           {"--distances " + d + " --gt-tolerance 0 --queries 0:5",
            "--queries 0:5: index 5 is outside the 3 queries (0..2)"},
           {"--distances " + d + " --gt-tolerance 0 --queries 5:1",
            "--queries \"5:1\": END is smaller than START"},
       }) {
    const Result r = RunCli("evaluate " + args + " --out " + out_.string());
    EXPECT_NE(r.exit_code, 0) << args;
    EXPECT_NE(r.output.find("error: " + message), std::string::npos) << args << "\n" << r.output;
    ExpectNoOutput();
  }
}

// Gardens Point Walking, first 20 frames of day_left (references) and night_right (queries),
// SqueezeNet fire9/concat: a real model end to end.
TEST(MatchEvaluateIntegration, GardensPointSubset) {
  VPRFILTER_REQUIRE_SHARED("data/GardensPointWalking/night_right");
  const fs::path shared = testing::SharedDirIfPresent();
  const fs::path card = fs::path(VPRFILTER_MODELS_DIR) / "squeezenet_v1.0_caffe.json";
  if (!fs::exists(card)) GTEST_SKIP() << card << " not found";
  testing::TempDir tmp;
  for (const char* folder : {"day_left", "night_right"}) {
    fs::create_directory(tmp / folder);
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(shared / "data/GardensPointWalking" / folder)) {
      files.push_back(e.path());
    }
    std::sort(files.begin(), files.end());
    for (size_t i = 0; i < 20 && i < files.size(); ++i) {
      fs::create_symlink(files[i], tmp / folder / files[i].filename());
    }
  }
  const fs::path out = tmp / "out";
  const Result r =
      RunCli("match --model " + card.string() + " --layer fire9/concat --reference " +
             (tmp / "day_left").string() + " --query " + (tmp / "night_right").string() +
             " --out " + out.string() + " --gt-tolerance 2 --no-cache --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ReadNpy((out / "distances.npy").string()).shape(), (Shape{20, 20}));
  const nlohmann::json summary = ReadJson(out / "summary.json");
  for (const char* key : kMetricKeys) EXPECT_TRUE(summary.contains(key)) << key;
  EXPECT_GE(summary["max_f1_paper"].get<double>(), summary["f1_floor"].get<double>() - 1e-12);
  EXPECT_GT(summary["recall_at_20"].get<double>(), 0.99);  // every reference is in the top 20
}

}  // namespace
}  // namespace vprfilter
