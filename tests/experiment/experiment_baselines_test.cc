// Comparison rows of the experiment ("baselines"): another model and layer, descriptors computed
// elsewhere (.npy) and raw pixels, each evaluated under the grid's protocol, and bad input.

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/descriptors/descriptor_store.h"
#include "vprfilter/descriptors/image_describer.h"
#include "vprfilter/descriptors/pixel_descriptor.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/experiment/experiment.h"
#include "vprfilter/matching/distance.h"
#include "vprfilter/model/model.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr int kPlaces = 16;

// The rows of `all` at `indices`.
Tensor Rows(const Tensor& all, const std::vector<int64_t>& indices) {
  Tensor rows({static_cast<int64_t>(indices.size()), all.dim(1)});
  for (size_t i = 0; i < indices.size(); ++i) {
    std::copy_n(all.data() + indices[i] * all.dim(1), all.dim(1), rows.data() + i * all.dim(1));
  }
  return rows;
}

class ExperimentBaselinesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    testing::WriteRandomCaffeModel(tmp_.path(), testing::kTinyPooledPrototxt, 2);
    fs::create_directory(tmp_ / "other");
    testing::WriteRandomCaffeModel(tmp_ / "other", testing::kTinyPooledPrototxt, 5);
    testing::TraverseFiles traverse = testing::WriteNoisyTraverse(tmp_.path(), kPlaces);
    references_ = std::move(traverse.references);
    queries_ = std::move(traverse.queries);
    // External descriptors: every reference and query of the folders. The queries are their
    // places' descriptors plus noise, except places 4 and 5, which look alike.
    external_refs_ = testing::RandomMatrix(kPlaces, 6, 1);
    external_queries_ = testing::RandomMatrix(kPlaces, 6, 2);
    for (int64_t i = 0; i < external_queries_.size(); ++i) {
      external_queries_.data()[i] = external_refs_.data()[i] + 0.3f * external_queries_.data()[i];
    }
    WriteNpy((tmp_ / "refs.npy").string(), external_refs_);
    WriteNpy((tmp_ / "queries.npy").string(), external_queries_);
    config_ = (tmp_ / "experiment.json").string();
  }
  // No filter layers and no same-layer filter: the grid is the unfiltered row only (no
  // calibration), then the baselines. Queries 2, 6 and 10 calibrate; references 1..14 are tested.
  void WriteConfig(const std::string& baselines) {
    std::ofstream(config_) << R"({"name": "tiny", "model": "tiny.prototxt",
      "weights": "tiny.caffemodel", "reference": "reference", "query": "query",
      "gt_tolerance": 1, "resize": "linear", "test_references": "1:14",
      "calibration": {"queries": [2, 6, 10], "hard_offset": 3, "negatives": 2},
      "extraction_layers": ["relu2"], "same_layer": false, "calibration_counts": [],
      "baselines": )" << baselines
                           << "}";
  }
  ExperimentOptions Options() const {
    ExperimentOptions o;
    o.out_dir = (tmp_ / "out").string();
    o.cache.dir = (tmp_ / "cache").string();
    return o;
  }
  // The metrics of the grid's protocol computed directly: test queries = all but the calibration
  // ones, references 1..14, frame tolerance 1, window 1.
  nlohmann::json Expected(const Tensor& all_refs, const Tensor& all_queries,
                          DistanceKind distance) const {
    std::vector<int64_t> test_queries, test_refs;
    for (int64_t q = 0; q < kPlaces; ++q) {
      if (q != 2 && q != 6 && q != 10) test_queries.push_back(q);
    }
    for (int64_t r = 1; r <= 14; ++r) test_refs.push_back(r);
    const GroundTruth truth = GroundTruth::FromFrameTolerance(kPlaces, kPlaces, 1)
                                  .Select(test_queries)
                                  .SelectReferences(test_refs);
    const Tensor d =
        Distances(distance, Rows(all_queries, test_queries), Rows(all_refs, test_refs));
    return MetricsToJson(Evaluate(MatchPlaces(d, 1, 20), truth));
  }
  std::string ErrorOfRun() const {
    return testing::ErrorMessageOf(
        [&] { RunExperiment(ReadExperimentConfig(config_), Options()); });
  }

  testing::TempDir tmp_;
  std::string config_;
  std::vector<std::string> references_, queries_;
  Tensor external_refs_, external_queries_;
};

void ExpectSameMetrics(const nlohmann::json& got, const nlohmann::json& expected) {
  for (const char* key :
       {"max_f1_paper", "f1_floor", "f1_from_recall_at_1", "recall_at_1", "recall_at_5", "auprc",
        "max_f1_standard", "num_queries", "num_references"}) {
    ASSERT_TRUE(got.contains(key)) << key;
    if (expected[key].is_number_float()) {
      EXPECT_NEAR(got[key].get<double>(), expected[key].get<double>(), 1e-9) << key;
    } else {
      EXPECT_EQ(got[key], expected[key]) << key;
    }
  }
}

TEST_F(ExperimentBaselinesTest, EveryKindUnderTheGridsProtocol) {
  WriteConfig(R"j([
      {"name": "other net relu1", "model": "other/tiny.prototxt",
       "weights": "other/tiny.caffemodel", "resize": "linear", "layer": "relu1"},
      {"name": "NetVLAD (external)", "reference_descriptors": "refs.npy",
       "query_descriptors": "queries.npy"},
      {"name": "SeqSLAM pixels", "descriptor": "seqslam-pixels", "width": 16, "height": 8,
       "patch_size": 4}])j");
  const ExperimentConfig config = ReadExperimentConfig(config_);
  ASSERT_EQ(config.baselines.size(), 3u);
  EXPECT_EQ(config.baselines[0].source, BaselineSource::kModel);
  EXPECT_EQ(config.baselines[1].distance, DistanceKind::kCosine);
  EXPECT_EQ(config.baselines[2].distance, DistanceKind::kSad);
  std::vector<std::string> done;
  ExperimentOptions options = Options();
  options.row_done = [&](const ExperimentRow& r) { done.push_back(ConfigurationName(r)); };
  const ExperimentResult result = RunExperiment(config, options);
  ASSERT_EQ(result.rows.size(), 4u);
  EXPECT_THAT(done, ::testing::ElementsAre("no filter", "other net relu1", "NetVLAD (external)",
                                           "SeqSLAM pixels"));
  for (size_t i = 1; i < 4; ++i) {
    EXPECT_EQ(result.rows[i].kind, ExperimentRowKind::kBaseline);
    EXPECT_EQ(result.rows[i].baseline, config.baselines[i - 1].name);
  }
  EXPECT_EQ(result.rows[1].extraction_layer, "relu1");
  EXPECT_EQ(result.rows[2].extraction_layer, "");

  // The model baseline: the other network's relu1 descriptors, cosine distances.
  ModelSource other;
  other.model = (tmp_ / "other" / "tiny.prototxt").string();
  other.weights = (tmp_ / "other" / "tiny.caffemodel").string();
  other.resize = ResizeMethod::kLinear;
  Model model = LoadModel(other);
  const DescribeImagesOptions d{"relu1", 16, {}};
  ExpectSameMetrics(result.rows[1].metrics,
                    Expected(DescribeImages(*model.network, model.preprocessing, references_, d),
                             DescribeImages(*model.network, model.preprocessing, queries_, d),
                             DistanceKind::kCosine));
  // The external descriptors: their test rows, cosine.
  ExpectSameMetrics(result.rows[2].metrics,
                    Expected(external_refs_, external_queries_, DistanceKind::kCosine));
  // The pixels: SAD of the library's seqslam-pixels descriptors.
  const PixelDescriptorOptions pixels{16, 8, 4};
  ExpectSameMetrics(result.rows[3].metrics,
                    Expected(DescribePixelFiles(references_, pixels),
                             DescribePixelFiles(queries_, pixels), DistanceKind::kSad));

  // Tables, CSV and results.json name the baselines; max_f1.png has them as a group.
  std::ifstream md_in(tmp_ / "out" / "results.md");
  const std::string md((std::istreambuf_iterator<char>(md_in)), std::istreambuf_iterator<char>());
  EXPECT_THAT(md, HasSubstr("| F1 from R@1 |"));
  EXPECT_THAT(md, HasSubstr("| relu1 | other net relu1 | 0 |"));
  EXPECT_THAT(md, HasSubstr("| - | NetVLAD (external) | 0 |"));
  std::ifstream csv_in(tmp_ / "out" / "results.csv");
  const std::string csv((std::istreambuf_iterator<char>(csv_in)), std::istreambuf_iterator<char>());
  EXPECT_THAT(
      csv,
      HasSubstr("calibration_sets,baseline,sequence,max_f1_paper,f1_floor,f1_from_recall_at_1"));
  EXPECT_THAT(csv, HasSubstr(",baseline,,0,0,SeqSLAM pixels,"));
  std::ifstream json_in(tmp_ / "out" / "results.json");
  const nlohmann::json results = nlohmann::json::parse(json_in);
  const nlohmann::json& rows = results["rows"];
  EXPECT_FALSE(rows[0].contains("baseline"));
  EXPECT_EQ(rows[1]["baseline"]["source"], "model");
  EXPECT_EQ(rows[1]["baseline"]["layer"], "relu1");
  EXPECT_EQ(rows[2]["baseline"]["reference_descriptors"], (tmp_ / "refs.npy").string());
  EXPECT_EQ(rows[3]["baseline"]["distance"], "sad");
  EXPECT_EQ(rows[3]["baseline"]["pixels"]["patch_size"], 4);
  EXPECT_EQ(rows[3]["kind"], "baseline");
  EXPECT_TRUE(fs::exists(tmp_ / "out" / "max_f1.png"));
}

// A descriptor store manifest (describe --shard) is read as its concatenated rows.
TEST_F(ExperimentBaselinesTest, DescriptorStoreManifestsAreReadLikeNpyFiles) {
  DescriptorStoreInfo info;
  info.dim = 6;
  info.batch_size = 3;
  for (const std::string& path : references_)
    info.names.push_back(fs::path(path).filename().string());
  const std::string manifest = (tmp_ / "refs.json").string();
  for (int64_t i = 0; i < 2; ++i) {
    const RowRange rows = ShardRows(kPlaces, info.batch_size, {i, 2});
    Tensor part({rows.count, 6});
    std::copy_n(external_refs_.data() + rows.first * 6, rows.count * 6, part.data());
    WriteDescriptorShard(manifest, {i, 2}, info, part);
  }
  ASSERT_TRUE(CompleteDescriptorManifest(manifest, 2).empty());
  WriteConfig(R"j([
      {"name": "npy", "reference_descriptors": "refs.npy", "query_descriptors": "queries.npy"},
      {"name": "store", "reference_descriptors": "refs.json",
       "query_descriptors": "queries.npy"}])j");
  const ExperimentResult result = RunExperiment(ReadExperimentConfig(config_), Options());
  ASSERT_EQ(result.rows.size(), 3u);
  EXPECT_EQ(result.rows[2].metrics, result.rows[1].metrics);
  EXPECT_GT(result.rows[2].metrics["num_queries"].get<int64_t>(), 0);
}

TEST_F(ExperimentBaselinesTest, BadInputNamesTheFileAndKey) {
  // Files of the wrong shape or content, and a missing file: errors before anything runs.
  WriteNpy((tmp_ / "short.npy").string(), testing::RandomMatrix(kPlaces - 1, 6, 3));
  WriteNpy((tmp_ / "wide.npy").string(), testing::RandomMatrix(kPlaces, 7, 3));
  Tensor bad = testing::RandomMatrix(kPlaces, 6, 3);
  bad.data()[13] = NAN;
  WriteNpy((tmp_ / "nan.npy").string(), bad);
  const auto files = [](const std::string& refs, const std::string& queries) {
    return fmt::format(R"([{{"name": "ext", "reference_descriptors": "{}",
                             "query_descriptors": "{}"}}])",
                       refs, queries);
  };
  for (const auto& [baselines, messages] :
       std::vector<std::pair<std::string, std::vector<std::string>>>{
           {files("short.npy", "queries.npy"),
            {"baselines[0] (ext): reference_descriptors", "short.npy",
             "expected 16 x D descriptors (one row per image of", "got 15x6"}},
           {files("refs.npy", "wide.npy"),
            {"reference_descriptors", "refs.npy", "has D = 6 but query_descriptors", "D = 7"}},
           {files("refs.npy", "nan.npy"), {"query_descriptors", "nan.npy", "row 2 value 1"}},
           {files("refs.npy", "missing.npy"),
            {"baselines[0] (ext): query_descriptors", "missing.npy"}},
           {R"([{"name": "b", "model": "other/tiny.prototxt", "weights": "other/tiny.caffemodel",
                 "layer": "nope"}])",
            {"baselines[0] (b)", "nope"}},
       }) {
    WriteConfig(baselines);
    const std::string error = ErrorOfRun();
    for (const std::string& message : messages) {
      EXPECT_THAT(error, HasSubstr(message)) << baselines;
    }
    // Failed before the grid: no output at all.
    EXPECT_FALSE(fs::exists(tmp_ / "out" / "results.md")) << baselines;
    EXPECT_FALSE(fs::exists(tmp_ / "out" / "filters")) << baselines;
  }
  // Config errors name the key.
  for (const auto& [baselines, message] : std::vector<std::pair<std::string, std::string>>{
           {R"([{"name": "b", "model": "other/tiny.prototxt", "layers": "relu1"}])",
            "key 'baselines[0].layer' is required"},
           {R"([{"name": "b", "model": "m", "layer": "relu1", "extra": 1}])",
            "unknown key 'baselines[0].extra'"},
           {R"([{"name": "b", "model": "m", "layer": "l", "descriptor": "seqslam-pixels"}])",
            "'baselines[0]' (b) needs exactly one of"},
           {R"([{"name": "b", "reference_descriptors": "refs.npy"}])",
            "key 'baselines[0].query_descriptors' is required"},
           {R"([{"name": "b", "descriptor": "sift"}])",
            "'baselines[0].descriptor' is 'sift', expected 'seqslam-pixels'"},
           {R"([{"name": "b", "descriptor": "seqslam-pixels", "patch_size": 1}])",
            "PixelDescriptorOptions::patch_size must be >= 2"},
           {R"([{"name": "b", "reference_descriptors": "r", "query_descriptors": "q",
                 "distance": "l2"}])",
            "'baselines[0].distance': distance 'l2'"},
           {R"([{"descriptor": "seqslam-pixels"}])", "key 'baselines[0].name' is required"},
           {R"([{"name": "a,b", "descriptor": "seqslam-pixels"}])", "'baselines[0].name' must be"},
           {R"([{"name": "p", "descriptor": "seqslam-pixels"},
                {"name": "p", "descriptor": "seqslam-pixels"}])",
            "'baselines[1].name' p is used twice"},
           {R"({"name": "p"})", "'baselines' must be a list"},
       }) {
    WriteConfig(baselines);
    EXPECT_THAT(testing::ErrorMessageOf([&] { ReadExperimentConfig(config_); }), HasSubstr(message))
        << baselines;
  }
}

TEST_F(ExperimentBaselinesTest, CommandPrintsBaselineRowsAndTheRowKindRoundTrips) {
  WriteConfig(R"([{"name": "SeqSLAM pixels", "descriptor": "seqslam-pixels"}])");
  const testing::CommandResult r =
      testing::RunCommand(std::string(VPRFILTER_CLI) + " experiment " + config_ + " --out " +
                          (tmp_ / "out").string() + " --cache-dir " + (tmp_ / "cache").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, ::testing::ContainsRegex("baseline SeqSLAM pixels: max F1 \\(paper\\) "
                                                 "[0-9]\\.[0-9]{4}\n"));
  EXPECT_THAT(r.output, ::testing::ContainsRegex("\n- +SeqSLAM pixels +0 "));
  EXPECT_THAT(r.output, HasSubstr("F1 from R@1"));  // the table's headers are never cut
  EXPECT_EQ(ExperimentRowKindFromString("baseline"), ExperimentRowKind::kBaseline);
  EXPECT_STREQ(ToString(ExperimentRowKind::kBaseline), "baseline");
}

}  // namespace
}  // namespace vprfilter
