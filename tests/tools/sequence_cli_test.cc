// End-to-end tests of `vprfilter sequence`: output files like `evaluate`'s, the queries without a
// sequence match left out and named, both placements, and bad input naming its flag.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

#include <nlohmann/json.hpp>

#include "test_support.h"
#include "vprfilter/core/npy.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;

testing::CommandResult RunCli(const std::string& args) {
  return testing::RunCommand(std::string(VPRFILTER_CLI) + " sequence " + args);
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

class SequenceCliTest : public ::testing::Test {
 protected:
  static constexpr int kFrames = 12;
  void SetUp() override {
    // Noisy single frames on a clean diagonal: query q is at reference q.
    std::mt19937 rng(4);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    Tensor d({kFrames, kFrames});
    for (int q = 0; q < kFrames; ++q)
      for (int r = 0; r < kFrames; ++r)
        d.data()[q * kFrames + r] = 0.3f * u(rng) + (q == r ? 0 : 1.0f);
    distances_ = (tmp_ / "distances.npy").string();
    WriteNpy(distances_, d);
    out_ = tmp_ / "out";
  }
  std::string Args(const std::string& extra) const {
    return "--distances " + distances_ + " --out " + out_.string() + " " + extra;
  }

  testing::TempDir tmp_;
  std::string distances_;
  fs::path out_;
};

TEST_F(SequenceCliTest, WritesEvaluateOutputsAndNamesTheExcludedQueries) {
  const auto r = RunCli(Args("--ds 4 --gt-tolerance 0 --uniqueness-window 2"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("not evaluated (no sequence match): 0..1, 10..11"), std::string::npos)
      << r.output;
  const auto lines = ReadLines(out_ / "matches.csv");
  ASSERT_EQ(lines.size(), kFrames - 4 + 1u);
  EXPECT_EQ(lines[0], "query,best_reference,distance,quality,correct,top");
  EXPECT_EQ(lines[1].rfind("2,2,", 0), 0u) << lines[1];  // original index, clean diagonal
  const nlohmann::json s = ReadJson(out_ / "summary.json");
  for (const char* key : {"max_f1_paper", "recall_at_1", "recall_at_20", "auprc", "f1_floor"}) {
    EXPECT_TRUE(s.contains(key)) << key;
  }
  EXPECT_EQ(s["num_queries"], kFrames - 4);
  EXPECT_EQ(s["recall_at_1"], 1.0);
  EXPECT_EQ(s["protocol"]["mode"], "sequence");
  EXPECT_EQ(s["protocol"]["sequence"]["placement"], "original");
  EXPECT_EQ(s["protocol"]["sequence"]["ds_used"], 4);
  EXPECT_EQ(s["protocol"]["sequence"]["unmatched_queries"], "excluded");
  EXPECT_EQ(s["protocol"]["sequence"]["queries_without_sequence_match"],
            (std::vector<int>{0, 1, 10, 11}));
  EXPECT_EQ(s["protocol"]["query_indices"].size(), kFrames - 4u);
  EXPECT_TRUE(fs::exists(out_ / "pr_paper.csv"));
  EXPECT_TRUE(fs::exists(out_ / "pr_standard.csv"));
}

TEST_F(SequenceCliTest, CausalPlacementAndQuerySubset) {
  const auto r =
      RunCli(Args("--ds 4 --gt-tolerance 0 --placement causal --uniqueness-window 2 "
                  "--queries 2:1:7"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json s = ReadJson(out_ / "summary.json");
  EXPECT_EQ(s["protocol"]["sequence"]["placement"], "causal");
  // Causal: frames 0..3 have no past sequence; of the asked 2..7, 4..7 are evaluated.
  EXPECT_EQ(s["protocol"]["query_indices"], (std::vector<int>{4, 5, 6, 7}));
  EXPECT_EQ(s["protocol"]["sequence"]["queries_without_sequence_match"], (std::vector<int>{2, 3}));
}

TEST_F(SequenceCliTest, WithoutGroundTruthOnlyMatches) {
  const auto r = RunCli(Args("--ds 4 --uniqueness-window 2"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ReadLines(out_ / "matches.csv").at(0), "query,best_reference,distance,quality,top");
  EXPECT_EQ(ReadJson(out_ / "summary.json")["protocol"]["mode"], "sequence");
  EXPECT_FALSE(fs::exists(out_ / "pr_paper.csv"));
}

TEST_F(SequenceCliTest, BadInputNamesTheFlagAndWritesNothing) {
  auto r = RunCli(Args("--gt-tolerance 0 --ds 20"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--ds = 20 is longer than the traverse"), std::string::npos) << r.output;
  r = RunCli(Args("--ds 4 --vmin 2"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--vmin (2) must be <= --vmax (1.2)"), std::string::npos) << r.output;
  r = RunCli(Args("--ds 4 --uniqueness-window 3"));
  EXPECT_NE(r.output.find("--uniqueness-window must be even"), std::string::npos) << r.output;
  r = RunCli(Args("--ds 4 --window 3"));
  EXPECT_NE(r.output.find("--uniqueness-window"), std::string::npos) << r.output;
  Tensor bad({kFrames, kFrames}, 1.0f);
  bad.data()[5 * kFrames + 7] = NAN;
  WriteNpy(distances_, bad);
  r = RunCli(Args("--ds 4 --gt-tolerance 0"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("the distance of query 5 to reference 7 is not finite"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(out_));
}

}  // namespace
}  // namespace vprfilter
