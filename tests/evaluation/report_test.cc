#include "vprfilter/evaluation/report.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "evaluation/report_parts.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

fs::path FreshDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("vprfilter_report_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(Base64, Rfc4648Vectors) {
  const std::pair<const char*, const char*> cases[] = {{"", ""},
                                                       {"f", "Zg=="},
                                                       {"fo", "Zm8="},
                                                       {"foo", "Zm9v"},
                                                       {"foob", "Zm9vYg=="},
                                                       {"fooba", "Zm9vYmE="},
                                                       {"foobar", "Zm9vYmFy"}};
  for (const auto& [plain, encoded] : cases) {
    EXPECT_EQ(report::Base64Encode(plain), encoded) << plain;
    EXPECT_EQ(report::Base64Decode(encoded), plain) << encoded;
  }
  const std::string binary("\x00\xff\x10\x80\x7f", 5);
  EXPECT_EQ(report::Base64Decode(report::Base64Encode(binary)), binary);
  EXPECT_THROW(report::Base64Decode("Zm9"), Error);
  EXPECT_THROW(report::Base64Decode("Zm9*"), Error);
}

TEST(HtmlEscape, EscapesMarkup) {
  EXPECT_EQ(report::HtmlEscape("a<b>&\"c'"), "a&lt;b&gt;&amp;&quot;c&#39;");
}

TEST(ArgmaxHeatmap, CountsMapsAbovetheMeanPeak) {
  // 3 maps of 2 x 2; peaks 5 (at 1), 1 (at 0, ties: first), 9 (at 3); mean peak 5: only the map
  // with peak 9 is strictly above it (5 is not).
  const Tensor out({3, 2, 2}, {0, 5, 1, 2, /**/ 1, 1, 1, 1, /**/ 0, 0, 0, 9});
  const Tensor h = ArgmaxHeatmap(out);
  ASSERT_EQ(h.shape(), (Shape{2, 2}));
  EXPECT_EQ(h.values(), (std::vector<float>{0, 0, 0, 1}));
}

TEST(ArgmaxHeatmap, BatchOfOneAndTiesAtTheFirstPosition) {
  // Peaks 4 (tie at 0 and 2: first), 4 (at 3), 0: mean 8/3, two maps above it.
  const Tensor out({1, 3, 2, 2}, {4, 1, 4, 0, /**/ 1, 2, 3, 4, /**/ 0, 0, 0, 0});
  EXPECT_EQ(ArgmaxHeatmap(out).values(), (std::vector<float>{1, 0, 0, 1}));
  // All peaks equal: none exceeds the mean.
  EXPECT_EQ(ArgmaxHeatmap(Tensor({2, 1, 2}, {1, 3, 3, 1})).values(), (std::vector<float>{0, 0}));
}

TEST(ArgmaxHeatmap, RejectsOtherShapes) {
  EXPECT_THROW(ArgmaxHeatmap(Tensor({2, 2})), Error);
  EXPECT_THROW(ArgmaxHeatmap(Tensor({2, 1, 2, 2})), Error);
  EXPECT_THROW(ArgmaxHeatmap(Tensor({1, 1, 1}, {NAN})), Error);
}

// Set VPRFILTER_KEEP_PLOTS=DIR to keep the report for a look.
void Keep(const fs::path& dir) {
  if (const char* keep = std::getenv("VPRFILTER_KEEP_PLOTS")) {
    for (const auto& entry : fs::directory_iterator(dir)) {
      fs::copy_file(entry.path(), fs::path(keep) / entry.path().filename(),
                    fs::copy_options::overwrite_existing);
    }
  }
}

TEST(WriteReport, WritesEveryPictureAndASelfContainedPage) {
  const fs::path dir = FreshDir("full");
  constexpr int64_t kQ = 20, kR = 30;
  // Query q is nearest to reference q (a diagonal), except every fifth, which is off by 7.
  Tensor distances({kQ, kR});
  for (int64_t q = 0; q < kQ; ++q) {
    const int64_t near = q % 5 == 4 ? q + 7 : q;
    for (int64_t r = 0; r < kR; ++r) {
      distances.data()[q * kR + r] = 0.2f + 0.6f * static_cast<float>(std::abs(r - near)) / kR +
                                     0.01f * static_cast<float>((q * 7 + r * 3) % 5);
    }
  }
  const GroundTruth truth = GroundTruth::FromFrameTolerance(kR, kQ, 1);
  const std::vector<QueryMatch> matches = MatchPlaces(distances, 1, 20);
  const EvaluationReport metrics = Evaluate(matches, truth);

  const fs::path images = FreshDir("images");
  ReportInputs in;
  for (int64_t k = 0; k < kR; ++k) {
    cv::Mat image(48, 64, CV_8UC3, cv::Scalar(static_cast<double>(k * 8), 100, 200));
    const std::string path = (images / fmt::format("r{}.png", k)).string();
    cv::imwrite(path, image);
    in.reference_images.push_back(path);
    if (k < kQ) {
      const std::string qp = (images / fmt::format("q{}.png", k)).string();
      cv::imwrite(qp, image * 0.5);
      in.query_images.push_back(qp);
    }
  }
  in.title = "synthetic <test>";
  in.summary = MetricsToJson(metrics);
  in.summary["protocol"] = {{"dataset", "synthetic"}, {"tolerance", 1}};
  in.metrics = &metrics;
  in.distances = &distances;
  in.matches = &matches;
  in.truth = &truth;
  Tensor before({13, 13}), after({13, 13});
  for (int i = 0; i < 169; ++i) {
    before.data()[i] = static_cast<float>(i % 7);
    after.data()[i] = static_cast<float>(i % 3);
  }
  in.heatmap_before = before;
  in.heatmap_after = after;
  WriteReport(dir.string(), in);
  Keep(dir);

  const std::pair<const char*, cv::Size> expected[] = {
      {"pr_paper.png", {1000, 600}},
      {"pr_standard.png", {1000, 600}},
      {"distances.png", {840, 530}},         // 30 x 20 cells of 20 px + margins
      {"matches.png", {1528, 882}},          // 3 x 4 tiles of 496 x 208, 10 px apart
      {"filter_heatmap.png", {1030, 500}}};  // 2 maps of 13 x 30 px + margins
  const std::string html = ReadAll(dir / "report.html");
  for (const auto& [file, size] : expected) {
    const std::string bytes = ReadAll(dir / file);
    const cv::Mat image =
        cv::imdecode(std::vector<uchar>(bytes.begin(), bytes.end()), cv::IMREAD_COLOR);
    ASSERT_FALSE(image.empty()) << file;
    EXPECT_EQ(image.size(), size) << file;
    EXPECT_THAT(html, HasSubstr("data:image/png;base64," + report::Base64Encode(bytes))) << file;
  }
  // One inlined image decodes back to the file's bytes.
  const std::string marker = "data:image/png;base64,";
  const size_t start = html.find(marker) + marker.size();
  const std::string encoded = html.substr(start, html.find('"', start) - start);
  EXPECT_EQ(report::Base64Decode(encoded), ReadAll(dir / "pr_paper.png"));

  const nlohmann::json keys = MetricsToJson(metrics);
  for (const auto& [key, value] : keys.items()) EXPECT_THAT(html, HasSubstr(key));
  EXPECT_THAT(html, HasSubstr("synthetic &lt;test&gt;"));
  EXPECT_THAT(html, HasSubstr("Protocol"));
  EXPECT_THAT(html, HasSubstr(fmt::format("{:.4f}", metrics.paper.max_f1)));
  EXPECT_THAT(html, ::testing::Not(HasSubstr("<test>")));
  EXPECT_FALSE(fs::exists(dir / "report.html.tmp"));
}

TEST(WriteReport, MetricsOnlyAndNullAsNa) {
  const fs::path dir = FreshDir("minimal");
  const GroundTruth truth(3, {{}, {}});  // no query has a match: standard metrics are 0/0
  const std::vector<QueryMatch> matches = {{0, 1, {1}, 0.5f, 0.5, {}}, {1, 2, {2}, 0.4f, 0.3, {}}};
  const EvaluationReport metrics = Evaluate(matches, truth);
  ReportInputs in;
  in.metrics = &metrics;
  in.summary = {{"auprc", nullptr}, {"count", 3}, {"ratio", 0.123456}};
  WriteReport(dir.string(), in);
  EXPECT_TRUE(fs::exists(dir / "pr_paper.png"));
  EXPECT_TRUE(fs::exists(dir / "pr_standard.png"));
  EXPECT_FALSE(fs::exists(dir / "distances.png"));
  EXPECT_FALSE(fs::exists(dir / "matches.png"));
  EXPECT_FALSE(fs::exists(dir / "filter_heatmap.png"));
  const std::string html = ReadAll(dir / "report.html");
  EXPECT_THAT(html, HasSubstr("<td>auprc</td><td>n/a</td>"));
  EXPECT_THAT(html, HasSubstr("<td>count</td><td>3</td>"));
  EXPECT_THAT(html, HasSubstr("<td>ratio</td><td>0.1235</td>"));

  ReportInputs missing;
  EXPECT_THROW(WriteReport(dir.string(), missing), Error);
}

TEST(DrawDistances, LargeMatricesAreAveragedInBlocks) {
  // 2500 x 1200: blocks of ceil(2500 / 1000) = 3 entries, 834 x 400 cells of 1 px plus margins.
  Tensor distances({2500, 1200}, 0.5f);
  for (int64_t q = 0; q < 2500; ++q) distances.data()[q * 1200 + q % 1200] = 0.1f;
  const GroundTruth truth = GroundTruth::FromFrameTolerance(1200, 2500, 2);
  const std::vector<QueryMatch> matches = MatchPlaces(distances, 2, 1);
  const cv::Mat image = report::DrawDistances("large", distances, &matches, &truth);
  EXPECT_EQ(image.size(), cv::Size(400 + 240, 834 + 130));
  EXPECT_THROW(report::DrawDistances("bad", Tensor({3}), nullptr, nullptr), Error);
}

}  // namespace
}  // namespace vprfilter
