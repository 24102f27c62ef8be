// The experiment grid end to end on a small network and synthetic traverses.

#include "vprfilter/experiment/experiment.h"

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "experiment/experiment_charts.h"
#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/json_file.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using ::testing::HasSubstr;

class ExperimentTest : public ::testing::Test {
 protected:
  void SetUp() override {
    testing::WriteRandomCaffeModel(tmp_.path(), testing::kTinyPooledPrototxt, 2);
    testing::WriteNoisyTraverse(tmp_.path(), 16);
    config_ = (tmp_ / "experiment.json").string();
    WriteConfig("");
  }
  void WriteConfig(const std::string& extra) {
    std::ofstream(config_) << R"({"name": "tiny", "model": "tiny.prototxt",
      "weights": "tiny.caffemodel", "reference": "reference", "query": "query",
      "gt_tolerance": 1, "resize": "linear",
      "calibration": {"queries": [2, 6, 10], "hard_offset": 3, "negatives": 2,
                      "batch_size": 2},
      "extraction_layers": ["relu2"], "filter_layers": ["relu1"],
      "calibration_counts": [1, 3])"
                           << extra << "}";
  }
  ExperimentOptions Options() const {
    ExperimentOptions o;
    o.out_dir = (tmp_ / "out").string();
    o.cache.dir = (tmp_ / "cache").string();
    return o;
  }

  testing::TempDir tmp_;
  std::string config_;
};

TEST_F(ExperimentTest, RunsTheGridAndWritesTheTables) {
  const ExperimentConfig config = ReadExperimentConfig(config_);
  // The library prints nothing: it reports through the callbacks.
  ExperimentOptions options = Options();
  std::vector<std::string> started, reported;
  size_t iterations = 0, sets_done = 0, describe_starts = 0, describe_ends = 0;
  options.calibration_started = [&](const CalibrationStart& s) {
    started.push_back(s.filter_layer + " -> " + s.extract_layer + " " + std::to_string(s.sets));
  };
  options.calibration_progress = [&](const CalibrationProgress& p) {
    if (p.event == CalibrationProgress::Event::kIteration) ++iterations;
    if (p.event == CalibrationProgress::Event::kSetDone) ++sets_done;
  };
  options.describe_progress = [&](const DescribeProgress& p) {
    EXPECT_LE(p.done, p.total);
    if (p.done == 0) ++describe_starts;
    if (p.done == p.total) ++describe_ends;
  };
  options.row_done = [&](const ExperimentRow& r) { reported.push_back(ConfigurationName(r)); };
  ::testing::internal::CaptureStderr();
  const ExperimentResult result = RunExperiment(config, options);
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
  EXPECT_THAT(started, ::testing::ElementsAre("relu2 -> relu2 3", "relu1 -> relu2 3"));
  EXPECT_EQ(sets_done, 6u);
  EXPECT_GE(iterations, sets_done);
  EXPECT_EQ(describe_starts, 2 * result.rows.size());  // references and test queries per row
  EXPECT_EQ(describe_ends, describe_starts);
  const std::vector<ExperimentRow>& rows = result.rows;
  ASSERT_EQ(reported.size(), rows.size());
  for (size_t i = 0; i < rows.size(); ++i) EXPECT_EQ(reported[i], ConfigurationName(rows[i]));
  std::vector<std::string> kinds;
  for (const auto& r : rows) kinds.push_back(ToString(r.kind));
  EXPECT_THAT(kinds, ::testing::ElementsAre("none", "same-layer", "early", "random",
                                            "calibration-count", "calibration-count"));
  EXPECT_EQ(rows[0].maps_removed, 0);
  EXPECT_EQ(rows[2].filter_layer, "relu1");
  EXPECT_EQ(rows[3].maps_removed, rows[2].maps_removed);  // the random control's size
  EXPECT_EQ(rows[4].calibration_sets, 1);
  EXPECT_EQ(ConfigurationName(rows[0]), "no filter");
  EXPECT_EQ(ConfigurationName(rows[2]), "early relu1");
  EXPECT_EQ(ConfigurationName(rows[4]), "relu1 filter, 1 set");
  EXPECT_EQ(ConfigurationName(rows[5]), "relu1 filter, 3 sets");
  EXPECT_EQ(rows[5].maps_removed, rows[2].maps_removed);  // all 3 sets = the early filter
  for (const auto& r : rows) {
    EXPECT_TRUE(r.metrics.contains("max_f1_paper"));
    EXPECT_EQ(r.metrics.value("num_queries", 0), 13);  // 16 queries minus 3 calibration ones
  }
  for (const char* file :
       {"results.md", "results.csv", "results.json", "max_f1.png", "max_f1_relu2.png",
        "calibration_count.png", "filters/relu2__relu1.json", "filters/relu2__relu2.json",
        "reports/relu2__early_relu1/report.html", "reports/relu2__early_relu1/filter_heatmap.png",
        "reports/relu2__random_relu1/matches.png"}) {
    EXPECT_TRUE(fs::exists(tmp_ / "out" / file)) << file;
  }
  EXPECT_THAT(result.files,
              ::testing::ElementsAre("results.md", "results.csv", "results.json", "max_f1.png",
                                     "max_f1_relu2.png", "calibration_count.png"));
  std::ifstream csv(tmp_ / "out" / "results.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_THAT(header, HasSubstr("extraction_layer,kind,filter_layer,maps_removed"));

  // The paper's calibration modes are not recorded (filters of earlier runs still match).
  const json recorded =
      ReadJsonObject((tmp_ / "out" / "filters/relu2__relu1.json").string(), "filter")["options"];
  for (const char* key : {"objective", "aggregate", "cut"}) {
    EXPECT_FALSE(recorded.contains(key)) << key;
  }

  // A second run reuses the calibrated filters (their files are not rewritten).
  const auto before = fs::last_write_time(tmp_ / "out" / "filters/relu2__relu1.json");
  const std::vector<ExperimentRow> again = RunExperiment(config, Options()).rows;
  EXPECT_EQ(fs::last_write_time(tmp_ / "out" / "filters/relu2__relu1.json"), before);
  ASSERT_EQ(again.size(), rows.size());
  for (size_t i = 0; i < rows.size(); ++i) EXPECT_EQ(again[i].metrics, rows[i].metrics);
}

TEST_F(ExperimentTest, SweepsAndChartsEveryExtractionLayer) {
  WriteConfig(R"(, "extraction_layers": ["relu1", "relu2"], "same_layer": false,
                  "random_control": false)");
  const ExperimentResult result = RunExperiment(ReadExperimentConfig(config_), Options());
  std::vector<std::string> rows;
  for (const auto& r : result.rows) {
    rows.push_back(fmt::format("{} {} {} {}", r.extraction_layer, ToString(r.kind), r.filter_layer,
                               r.calibration_sets));
  }
  // relu1 has no earlier filter layer: its sweep uses the same-layer search.
  EXPECT_THAT(rows, ::testing::ElementsAre("relu1 none  0", "relu1 calibration-count relu1 1",
                                           "relu1 calibration-count relu1 3", "relu2 none  0",
                                           "relu2 early relu1 3", "relu2 calibration-count relu1 1",
                                           "relu2 calibration-count relu1 3"));
  EXPECT_THAT(result.files, ::testing::IsSupersetOf(
                                {"max_f1_relu1.png", "max_f1_relu2.png", "calibration_count.png"}));
  EXPECT_TRUE(fs::exists(tmp_ / "out" / "filters/relu1__relu1.json"));
}

// Test ranges, and the explicit dark and duplicate exclusions (never silent: they are listed).
TEST_F(ExperimentTest, SelectsTheTestSetAndListsWhatItDrops) {
  const cv::Mat black(30, 40, CV_8UC3, cv::Scalar::all(3));
  cv::imwrite((tmp_ / "query" / "img12.png").string(), black);      // a dark query
  cv::imwrite((tmp_ / "reference" / "img13.png").string(), black);  // a dark aligned reference
  fs::copy_file(tmp_ / "reference" / "img4.png", tmp_ / "reference" / "img5.png",
                fs::copy_options::overwrite_existing);  // references 4 and 5 are one file
  WriteConfig(R"(, "test_queries": "3:15", "test_references": "1:15",
                  "exclude_dark_below": 10, "exclude_duplicates": true)");
  const ExperimentConfig config = ReadExperimentConfig(config_);
  EXPECT_THROW(SelectExperimentTestSet(config, {}, {}), Error);  // 3:15 is past empty folders
  // The calibration queries 6 and 10 lie in 3:15: an explicit range must avoid them.
  try {
    RunExperiment(config, Options());
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("'test_queries' includes calibration query 6"));
  }
  WriteConfig(R"(, "test_queries": "3:5", "test_references": "1:15",
                  "exclude_dark_below": 10, "exclude_duplicates": true)");
  std::vector<std::string> queries, references;
  for (int i = 0; i < 16; ++i) {
    queries.push_back((tmp_ / "query" / fmt::format("img{}.png", i)).string());
    references.push_back((tmp_ / "reference" / fmt::format("img{}.png", i)).string());
  }
  ExperimentTestSet set =
      SelectExperimentTestSet(ReadExperimentConfig(config_), queries, references);
  EXPECT_THAT(set.queries, ::testing::ElementsAre(3));
  EXPECT_THAT(set.excluded_duplicate, ::testing::ElementsAre(4, 5));
  EXPECT_EQ(set.references.size(), 15u);
  WriteConfig(R"(, "test_references": "1:15", "exclude_dark_below": 10)");
  set = SelectExperimentTestSet(ReadExperimentConfig(config_), queries, references);
  EXPECT_THAT(set.excluded_dark, ::testing::ElementsAre(12, 13));
  EXPECT_THAT(set.queries, ::testing::ElementsAre(0, 1, 3, 4, 5, 7, 8, 9, 11, 14, 15));
  // End to end: 11 test queries against references 1..15 (query 0's true references 0, 1 -> 1).
  const ExperimentResult result = RunExperiment(ReadExperimentConfig(config_), Options());
  EXPECT_EQ(result.rows[0].metrics.value("num_queries", 0), 11);
  EXPECT_EQ(result.rows[0].metrics.value("num_references", 0), 15);
  std::ifstream md(tmp_ / "out" / "results.md");
  const std::string table((std::istreambuf_iterator<char>(md)), std::istreambuf_iterator<char>());
  EXPECT_THAT(table, HasSubstr("11 test queries (2 dropped: 2 dark, 0 duplicate) against 15"));
  // A dark calibration query is an error naming the file.
  cv::imwrite((tmp_ / "query" / "img6.png").string(), black);
  try {
    RunExperiment(ReadExperimentConfig(config_), Options());
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("calibration query 6 uses"));
    EXPECT_THAT(e.what(), HasSubstr("img6.png"));
  }
}

// The headline pair gets all sets and the sweep; the rest of the grid the first grid_sets.
TEST_F(ExperimentTest, HeadlinePairGetsAllSetsTheGridTheFirstOnes) {
  WriteConfig(R"(, "extraction_layers": ["relu1", "relu2"], "random_control": false,
                  "headline": {"filter_layer": "relu1", "extraction_layer": "relu2"},
                  "calibration": {"queries": [2, 6, 10], "hard_offset": 3, "negatives": 2,
                                  "batch_size": 2, "grid_sets": 1})");
  ExperimentOptions options = Options();
  std::vector<std::string> started;
  options.calibration_started = [&](const CalibrationStart& s) {
    started.push_back(s.filter_layer + " -> " + s.extract_layer + " " + std::to_string(s.sets));
  };
  const ExperimentResult result = RunExperiment(ReadExperimentConfig(config_), options);
  EXPECT_THAT(started,
              ::testing::ElementsAre("relu1 -> relu1 1", "relu2 -> relu2 1", "relu1 -> relu2 3"));
  std::vector<std::string> rows;
  for (const auto& r : result.rows) {
    rows.push_back(fmt::format("{} {} {} {}", r.extraction_layer, ToString(r.kind), r.filter_layer,
                               r.calibration_sets));
  }
  EXPECT_THAT(rows, ::testing::ElementsAre("relu1 none  0", "relu1 same-layer relu1 1",
                                           "relu2 none  0", "relu2 same-layer relu2 1",
                                           "relu2 early relu1 3", "relu2 calibration-count relu1 1",
                                           "relu2 calibration-count relu1 3"));
  const auto headline = [&](const std::string& extra) {
    WriteConfig(extra);
    try {
      ReadExperimentConfig(config_);
      return std::string("no error");
    } catch (const Error& e) {
      return std::string(e.what());
    }
  };
  EXPECT_THAT(headline(R"(, "headline": {"filter_layer": "relu1", "extraction_layer": "conv9"})"),
              HasSubstr("'headline.extraction_layer' conv9"));
  EXPECT_THAT(headline(R"(, "headline": {"filter_layer": "relu1"})"),
              HasSubstr("'headline.extraction_layer' is required"));
  EXPECT_THAT(headline(R"(, "calibration": {"queries": [2], "grid_sets": 1})"),
              HasSubstr("needs a 'headline' pair"));
  EXPECT_THAT(headline(R"(, "test_queries": "5:2")"), HasSubstr("'test_queries'"));
  EXPECT_THAT(headline(R"(, "exclude_dark_below": 300)"), HasSubstr("'exclude_dark_below'"));
}

// "sequence" adds a SeqSLAM twin after every row (baselines too), on the same descriptors; the
// sequence runs over the test span (calibration queries 6 and 10 included), only test queries
// with a sequence match are evaluated.
TEST_F(ExperimentTest, SequenceTwinsFollowEveryRow) {
  WriteConfig(R"(, "same_layer": false, "calibration_counts": [],
                  "baselines": [{"name": "pixels", "descriptor": "seqslam-pixels"}],
                  "sequence": [{"ds": 4, "contrast_window": 4, "uniqueness_window": 2},
                               {"ds": 4, "contrast_window": 4, "uniqueness_window": 2,
                                "placement": "causal"}])");
  const ExperimentResult result = RunExperiment(ReadExperimentConfig(config_), Options());
  std::vector<std::string> names;
  for (const auto& r : result.rows) names.push_back(ConfigurationName(r));
  EXPECT_THAT(names, ::testing::ElementsAre(
                         "no filter", "no filter + SeqSLAM", "no filter + SeqSLAM causal",
                         "early relu1", "early relu1 + SeqSLAM", "early relu1 + SeqSLAM causal",
                         "random relu1", "random relu1 + SeqSLAM", "random relu1 + SeqSLAM causal",
                         "pixels", "pixels + SeqSLAM", "pixels + SeqSLAM causal"));
  // 13 test queries in the span 0..15; centred ds 4: queries 0, 1, 14, 15 have no sequence.
  const ExperimentRow& twin = result.rows[1];
  EXPECT_THAT(twin.metrics["sequence_unmatched"].get<std::vector<int64_t>>(),
              ::testing::ElementsAre(0, 1, 14, 15));
  EXPECT_EQ(twin.metrics.value("num_queries", 0), 9);
  EXPECT_EQ(result.rows[2].metrics["sequence"].value("placement", ""), "causal");
  EXPECT_EQ(result.rows[0].metrics.value("num_queries", 0), 13);  // the single frame row
  // Each twin is compared with the no-filter row's twin of the same options, the baseline with
  // the no-filter row (of the first extraction layer), the early twin with the random twin.
  const std::vector<int64_t> no_filter = {-1, -1, -1, 0, 1, 2, 0, 1, 2, 0, 1, 2};
  const std::vector<int64_t> random = {-1, -1, -1, 6, 7, 8, -1, -1, -1, -1, -1, -1};
  for (size_t i = 0; i < result.rows.size(); ++i) {
    EXPECT_EQ(result.rows[i].no_filter_row, no_filter[i]) << i;
    EXPECT_EQ(result.rows[i].random_control_row, random[i]) << i;
  }
  EXPECT_EQ(result.rows[4].vs_no_filter->queries, 9);  // the twins' evaluated queries
  EXPECT_EQ(result.rows[4].outcomes.queries, result.rows[1].outcomes.queries);
  std::ifstream csv(tmp_ / "out" / "results.csv");
  const std::string table((std::istreambuf_iterator<char>(csv)), std::istreambuf_iterator<char>());
  EXPECT_THAT(table, HasSubstr("relu2,none,,0,0,,original,"));
  WriteConfig(R"(, "sequence": {"ds": 4, "vmin": 2, "vmax": 1})");
  EXPECT_THROW(ReadExperimentConfig(config_), Error);
  WriteConfig(R"(, "sequence": {"length": 4})");
  try {
    ReadExperimentConfig(config_);
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("'sequence': unknown key 'length'"));
  }
}

TEST(ExperimentChartTest, DrawsGroupsAndMissingValues) {
  testing::TempDir tmp;
  const BarChart chart{
      "title",
      "max F1",
      {{"a", {{"x", 0.5, {0, 0, 0}}, {"y", std::nan(""), {}}}}, {"b", {{"z", 1.0, {0, 0, 0}}}}}};
  WriteBarChart(chart, (tmp / "chart.png").string());
  const cv::Mat image = cv::imread((tmp / "chart.png").string());
  ASSERT_FALSE(image.empty());
  EXPECT_GT(image.cols, 200);
  EXPECT_THROW(WriteBarChart(chart, (tmp / "chart.jpg").string()), Error);
  EXPECT_THROW(WriteBarChart(chart, (tmp / "missing" / "chart.png").string()), Error);
}

TEST(ExperimentChartTest, SweepColoursGoFromLightToDark) {
  ExperimentRow first, last, none;
  first.kind = last.kind = ExperimentRowKind::kCalibrationCount;
  first.calibration_sets = 1;
  last.calibration_sets = 5;
  none.kind = ExperimentRowKind::kNone;
  EXPECT_GT(RowColour(first, 5)[0], RowColour(last, 5)[0]);
  EXPECT_NE(RowColour(none, 5), RowColour(last, 5));
}

// A sequence twin of a sweep row goes into its own group, led by the twin of the no-filter row.
TEST(ExperimentChartTest, SweepGroupsPerMatching) {
  std::vector<ExperimentRow> rows;
  SequenceOptions causal;
  causal.placement = SequencePlacement::kCausal;
  for (const int64_t sets : {0, 1, 3}) {
    for (const bool twin : {false, true}) {
      ExperimentRow r;
      r.kind = sets == 0 ? ExperimentRowKind::kNone : ExperimentRowKind::kCalibrationCount;
      r.extraction_layer = "relu2";
      r.filter_layer = sets == 0 ? "" : "relu1";
      r.calibration_sets = sets;
      if (twin) r.sequence = causal;
      r.metrics["max_f1_paper"] = 0.1 * static_cast<double>(sets) + (twin ? 0.5 : 0.0);
      rows.push_back(r);
    }
  }
  const std::vector<BarGroup> groups = CalibrationCountGroups(rows, 3);
  ASSERT_EQ(groups.size(), 2u);
  EXPECT_EQ(groups[0].label, "relu2 (filter relu1)");
  EXPECT_EQ(groups[1].label, "relu2 (filter relu1) + SeqSLAM causal");
  for (const BarGroup& g : groups) {
    ASSERT_EQ(g.bars.size(), 3u) << g.label;
    EXPECT_EQ(g.bars[0].label, "no filter");
    EXPECT_EQ(g.bars[1].label, "1 set");
    EXPECT_EQ(g.bars[2].label, "3 sets");
  }
  EXPECT_DOUBLE_EQ(groups[0].bars[0].value, 0.0);
  EXPECT_DOUBLE_EQ(groups[1].bars[0].value, 0.5);
  EXPECT_DOUBLE_EQ(groups[1].bars[2].value, 0.8);
}

// The command prints the library's reports: calibrations, descriptor passes, and one line per row
// with max F1 rounded to 4 decimals.
TEST_F(ExperimentTest, CommandPrintsProgress) {
  WriteConfig(R"(, "same_layer": false, "random_control": false, "calibration_counts": [])");
  const std::string command = std::string(VPRFILTER_CLI) + " experiment " + config_ + " --out " +
                              (tmp_ / "out").string() + " --cache-dir " + (tmp_ / "cache").string();
  const testing::CommandResult r = testing::RunCommand(command);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("calibrating relu1 -> relu2 on 3 sets"));
  EXPECT_THAT(r.output, HasSubstr("set 3/3 (query 10, reference 10): iteration in "));
  EXPECT_THAT(r.output, HasSubstr("[3/3] calibration sets in "));
  EXPECT_THAT(r.output, HasSubstr("[16/16] describe references at relu2 in "));
  EXPECT_THAT(r.output, HasSubstr("[13/13] describe test queries at relu2 in "));
  EXPECT_THAT(r.output, ::testing::ContainsRegex("relu2 \\| none  \\(0 maps\\): max F1 \\(paper\\) "
                                                 "[0-9]\\.[0-9][0-9][0-9][0-9]\n"));
  EXPECT_THAT(r.output, ::testing::ContainsRegex("relu2 \\| early relu1 \\([0-9]+ maps\\): max F1 "
                                                 "\\(paper\\) [0-9]\\.[0-9][0-9][0-9][0-9]\n"));
  // --quiet: only the table and the files written.
  const testing::CommandResult quiet = testing::RunCommand(command + " --quiet");
  ASSERT_EQ(quiet.exit_code, 0) << quiet.output;
  EXPECT_THAT(quiet.output, ::testing::Not(HasSubstr("describe")));
  EXPECT_THAT(quiet.output, ::testing::Not(HasSubstr("maps): max F1 (paper)")));
  EXPECT_THAT(quiet.output, HasSubstr("wrote in"));
  // The table: every header whole, and the notes that explain the comparison columns.
  EXPECT_THAT(quiet.output, ::testing::ContainsRegex(
                                "extraction layer +configuration +maps removed +max F1 \\(paper\\) "
                                "+F1 floor +F1 from R@1 +R@1 +R@5 +AUPRC +max F1 \\(standard\\) "
                                "+delta R@1 \\[95% CI\\] +delta max F1 \\(paper\\) \\[95% CI\\] "
                                "+p vs no filter +p vs random\n"));
  EXPECT_THAT(quiet.output,
              ::testing::ContainsRegex("relu2 +early relu1 +[0-9]+ +[0-9.]+ \\(= floor\\)"));
  EXPECT_THAT(quiet.output, HasSubstr("(10000 resamples, seed 1; docs/metrics.md)"));
  EXPECT_THAT(quiet.output, HasSubstr("(= floor): max F1 (paper) equals"));
}

TEST(ExperimentRowKindTest, NamesRoundTrip) {
  const std::vector<std::string> names = {"none",   "same-layer",        "early",
                                          "random", "calibration-count", "baseline",
                                          "soft",   "soft-random",       "soft-hard"};
  for (const std::string& name : names)
    EXPECT_EQ(ToString(ExperimentRowKindFromString(name)), name);
  EXPECT_EQ(ExperimentRowKindFromString("same-layer"), ExperimentRowKind::kSameLayer);
  try {
    ExperimentRowKindFromString("same layer");
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("'same layer'"));
  }
}

// calibration.objective / aggregate / cut reach the calibrations, are recorded in the filters,
// and a second run still reuses those filters.
TEST_F(ExperimentTest, CalibrationVariants) {
  const std::string calibration =
      R"(, "calibration_counts": [], "same_layer": false, "random_control": false,
          "calibration": {"queries": [2, 6, 10], "hard_offset": 3, "negatives": 2,
                          "batch_size": 2, )";
  const std::string filter = (tmp_ / "out" / "filters/relu2__relu1.json").string();
  WriteConfig(calibration + R"("objective": "cosine", "aggregate": "joint"})");
  ExperimentConfig config = ReadExperimentConfig(config_);
  EXPECT_EQ(config.objective, SearchObjective::kCosine);
  EXPECT_EQ(config.aggregate, AggregationMode::kJoint);
  EXPECT_EQ(config.cut, CutMode::kOwn);
  const ExperimentResult joint = RunExperiment(config, Options());
  json doc = ReadJsonObject(filter, "filter");
  EXPECT_EQ(doc["options"]["objective"], "cosine");
  EXPECT_EQ(doc["options"]["aggregate"], "joint");
  EXPECT_FALSE(doc["options"].contains("cut"));
  ASSERT_TRUE(doc.contains("joint"));
  ASSERT_EQ(joint.rows.size(), 2u);  // no filter, early
  EXPECT_EQ(joint.rows[1].maps_removed, doc["joint"]["selected_channels"].size());
  const auto before = fs::last_write_time(filter);
  RunExperiment(config, Options());
  EXPECT_EQ(fs::last_write_time(filter), before);

  WriteConfig(calibration + R"("cut": "validated"})");
  config = ReadExperimentConfig(config_);
  RunExperiment(config, Options());  // other options: calibrated again
  doc = ReadJsonObject(filter, "filter");
  EXPECT_EQ(doc["options"]["cut"], "validated");
  EXPECT_FALSE(doc["options"].contains("objective"));
  EXPECT_TRUE(doc["sets"][0].contains("own_best_iteration"));
}

// calibration.method soft: the rows soft, soft-random (the same weights permuted), soft-hard and
// its random control, each compared with no filter and with its control; reused on a rerun.
TEST_F(ExperimentTest, SoftMethodRowsAndTheirControls) {
  WriteConfig(R"(, "calibration_counts": [], "same_layer": false,
      "calibration": {"queries": [2, 6, 10], "hard_offset": 3, "negatives": 2, "cap": 0.5,
                      "method": "soft", "soft": {"max_steps": 4, "penalties": [0]}})");
  const ExperimentConfig config = ReadExperimentConfig(config_);
  EXPECT_EQ(config.method, CalibrationMethod::kSoft);
  EXPECT_EQ(config.soft.max_steps, 4);
  const ExperimentResult result = RunExperiment(config, Options());
  std::vector<std::string> kinds;
  for (const ExperimentRow& r : result.rows) kinds.push_back(ToString(r.kind));
  EXPECT_EQ(kinds,
            (std::vector<std::string>{"none", "soft", "soft-random", "soft-hard", "random"}));
  const std::string filter = (tmp_ / "out" / "filters/relu2__relu1.json").string();
  const FeatureMapFilter soft = ReadFeatureMapFilter(filter);
  EXPECT_FALSE(soft.channel_weights.empty());
  EXPECT_EQ(soft.extra["options"]["method"], "soft");
  const auto& rows = result.rows;
  EXPECT_EQ(rows[1].random_control_row, 2);  // soft against its permuted weights
  EXPECT_EQ(rows[3].random_control_row, 4);  // soft-hard against a random hard filter
  EXPECT_EQ(rows[3].maps_removed, rows[4].maps_removed);
  EXPECT_EQ(rows[3].maps_removed,
            static_cast<int64_t>(soft.extra["soft"]["hard_removed_channels"].size()));
  for (size_t i = 1; i < rows.size(); ++i) EXPECT_TRUE(rows[i].vs_no_filter) << i;
  const auto before = fs::last_write_time(filter);
  RunExperiment(config, Options());
  EXPECT_EQ(fs::last_write_time(filter), before);
  // The sweep re-votes greedy results.
  WriteConfig(R"(, "calibration": {"queries": [2, 6, 10], "method": "soft"})");
  EXPECT_THAT(testing::ErrorMessageOf([&] { ReadExperimentConfig(config_); }),
              HasSubstr("'calibration_counts' re-votes greedy per-set results"));
  WriteConfig(R"(, "calibration_counts": [], "calibration": {"queries": [2], "method": "soft"})");
  EXPECT_THAT(testing::ErrorMessageOf([&] { ReadExperimentConfig(config_); }),
              HasSubstr("needs at least 2"));
  WriteConfig(R"(, "calibration_counts": [],
      "calibration": {"queries": [2, 6], "method": "soft", "soft": {"max_step": 3}})");
  EXPECT_THAT(testing::ErrorMessageOf([&] { ReadExperimentConfig(config_); }),
              HasSubstr("calibration.soft.max_step"));
}

TEST_F(ExperimentTest, CalibrationVariantErrorsNameTheKeys) {
  const auto error = [&](const std::string& extra) {
    WriteConfig(extra);
    return testing::ErrorMessageOf([&] { ReadExperimentConfig(config_); });
  };
  const std::string calibration = R"(, "calibration": {"queries": [2, 6, 10], "hard_offset": 3, )";
  EXPECT_THAT(error(calibration + R"("objective": "cos"})"),
              HasSubstr("'calibration.objective' must be 'euclidean' or 'cosine', got 'cos'"));
  EXPECT_THAT(error(calibration + R"("aggregate": "sum"})"),
              HasSubstr("'calibration.aggregate' must be 'vote' or 'joint', got 'sum'"));
  EXPECT_THAT(error(calibration + R"("cut": 1})"),
              HasSubstr("'calibration.cut' has the wrong type"));
  // The sweep re-votes per-set results: not with joint or validated.
  EXPECT_THAT(error(calibration + R"("aggregate": "joint"})"),
              HasSubstr("'calibration_counts' re-votes the first n sets' own results"));
  EXPECT_THAT(error(calibration + R"("cut": "validated"})"), HasSubstr("'calibration_counts'"));
  const std::string no_sweep = R"(, "calibration_counts": [])";
  EXPECT_THAT(error(no_sweep + calibration + R"("cut": "validated", "aggregate": "joint"})"),
              HasSubstr("'calibration.cut' 'validated' cuts the per-set searches"));
  EXPECT_THAT(error(no_sweep + R"(, "calibration": {"queries": [2], "cut": "validated"})"),
              HasSubstr("needs at least 2 calibration sets"));
  EXPECT_EQ(error(no_sweep + calibration + R"("cut": "validated"})"), "");
}

TEST_F(ExperimentTest, ConfigErrorsNameTheKey) {
  WriteConfig(R"(, "extraction_layer": ["relu2"])");
  try {
    ReadExperimentConfig(config_);
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("extraction_layer"));
  }
  WriteConfig(R"(, "calibration_counts": [4])");
  EXPECT_THROW(ReadExperimentConfig(config_), Error);
  auto error = [&](const std::string& extra) {
    WriteConfig(extra);
    try {
      ReadExperimentConfig(config_);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_THAT(error(R"(, "comparison": {"resamples": 0})"),
              HasSubstr("'comparison': PairedBootstrapOptions::resamples must be >= 1, got 0"));
  EXPECT_THAT(error(R"(, "comparison": {"confidence": 95})"),
              HasSubstr("PairedBootstrapOptions::confidence"));
  EXPECT_THAT(error(R"(, "comparison": {"samples": 10})"),
              HasSubstr("unknown key 'comparison.samples'"));
  EXPECT_THAT(error(R"(, "comparison": 10)"), HasSubstr("'comparison' must be an object"));
  EXPECT_EQ(error(R"(, "comparison": {"resamples": 20, "seed": 5, "confidence": 0.9})"), "");
  const PairedBootstrapOptions read = ReadExperimentConfig(config_).comparison;
  EXPECT_EQ(read.resamples, 20);
  EXPECT_EQ(read.seed, 5u);
  EXPECT_EQ(read.confidence, 0.9);
  WriteConfig("");
  EXPECT_EQ(ReadExperimentConfig(config_).comparison.resamples, PairedBootstrapOptions{}.resamples);
}

// Every row against the no-filter row, the early filter against its random control: the figures
// in the rows, results.md, results.csv and results.json.
TEST_F(ExperimentTest, ComparesRowsWithNoFilterAndTheRandomControl) {
  WriteConfig(R"(, "calibration_counts": [1], "comparison": {"resamples": 500, "seed": 3})");
  const ExperimentConfig config = ReadExperimentConfig(config_);
  const std::vector<ExperimentRow> rows = RunExperiment(config, Options()).rows;
  ASSERT_EQ(rows.size(), 5u);  // none, same-layer, early, random, 1 set
  EXPECT_FALSE(rows[0].vs_no_filter);
  EXPECT_EQ(rows[0].no_filter_row, -1);
  for (size_t i = 1; i < rows.size(); ++i) {
    ASSERT_TRUE(rows[i].vs_no_filter) << i;
    EXPECT_EQ(rows[i].no_filter_row, 0);
    const PairedComparison& c = *rows[i].vs_no_filter;
    EXPECT_EQ(c.queries, 13);
    // A is the no-filter row, B this row: the figures are the rows' own metrics.
    EXPECT_EQ(c.a.recall_at_1, rows[0].metrics["recall_at_1"].get<double>());
    EXPECT_EQ(c.b.recall_at_1, rows[i].metrics["recall_at_1"].get<double>());
    EXPECT_EQ(c.b.max_f1, rows[i].metrics["max_f1_paper"].get<double>());
    EXPECT_EQ(c.b.f1_floor, rows[i].metrics["f1_floor"].get<double>());
    EXPECT_DOUBLE_EQ(c.recall_at_1.delta, c.b.recall_at_1 - c.a.recall_at_1);
    EXPECT_LE(c.recall_at_1.lower, c.recall_at_1.upper);
    EXPECT_EQ(c.options.resamples, 500);
    EXPECT_EQ(c.mcnemar.p_value, McNemarExactP(c.mcnemar.b, c.mcnemar.c));
    EXPECT_EQ(rows[i].vs_random_control.has_value(), i == 2) << i;
  }
  EXPECT_EQ(rows[2].random_control_row, 3);
  EXPECT_EQ(rows[2].vs_random_control->a.recall_at_1, rows[3].metrics["recall_at_1"]);

  const auto read = [&](const char* file) {
    std::ifstream in(tmp_ / "out" / file);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  const std::string md = read("results.md");
  EXPECT_THAT(md, HasSubstr("| extraction layer | configuration | maps removed | max F1 (paper) "
                            "| F1 floor | F1 from R@1 | R@1 | R@5 | AUPRC | max F1 (standard) | "
                            "delta R@1 [95% CI] | delta max F1 (paper) [95% CI] | p vs no filter "
                            "| p vs random |\n"));
  EXPECT_THAT(md, HasSubstr("(= floor)"));  // the paper's max F1 is always its floor
  EXPECT_THAT(md, HasSubstr("paired bootstrap over those queries (500 resamples, seed 3;"));
  EXPECT_THAT(md, HasSubstr("exact two-sided McNemar test of R@1"));
  // The no-filter row has no comparison; the early row has both p-values.
  EXPECT_THAT(md, ::testing::ContainsRegex("\\| no filter \\| 0 \\|.* \\| - \\| - \\| - "
                                           "\\| - \\|\n"));
  EXPECT_THAT(md, ::testing::ContainsRegex(
                      "\\| early relu1 \\|.* \\| [+-][0-9.]+ \\[[+-][0-9.]+, [+-][0-9.]+\\] "
                      "\\| [+-][0-9.]+ \\[[+-][0-9.]+, [+-][0-9.]+\\] \\| [0-9.e-]+ "
                      "\\| [0-9.e-]+ \\|\n"));
  const std::string csv = read("results.csv");
  EXPECT_THAT(csv, HasSubstr(",max_f1_standard,max_f1_at_floor,delta_recall_at_1,"
                             "delta_recall_at_1_lower,delta_recall_at_1_upper,delta_max_f1_paper,"
                             "delta_max_f1_paper_lower,delta_max_f1_paper_upper,"
                             "mcnemar_p_no_filter,mcnemar_p_random_control\n"));

  const json results = ReadJsonObject((tmp_ / "out" / "results.json").string(), "results");
  EXPECT_EQ(results["comparison"], json({{"resamples", 500}, {"confidence", 0.95}, {"seed", 3}}));
  const json& early = results["rows"][2];
  EXPECT_EQ(early["max_f1_at_floor"], true);
  EXPECT_EQ(early["comparisons"]["no_filter"]["against"]["configuration"], "no filter");
  EXPECT_EQ(early["comparisons"]["random_control"]["against"]["row"], 3);
  EXPECT_EQ(early["comparisons"]["random_control"]["mcnemar"]["b"],
            rows[2].vs_random_control->mcnemar.b);
  EXPECT_EQ(early["comparisons"]["no_filter"]["delta_recall_at_1"]["lower"],
            rows[2].vs_no_filter->recall_at_1.lower);
  EXPECT_TRUE(results["rows"][0]["comparisons"].empty());
}

}  // namespace
}  // namespace vprfilter
