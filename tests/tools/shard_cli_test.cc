// `vprfilter describe --shard I/N`, `merge-shards`, and the commands reading descriptor store
// manifests (build-database --descriptors, evaluate), against the unsharded paths on a tiny
// random-weight model.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "test_support.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/descriptors/descriptor_store.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;

testing::CommandResult RunCli(const std::string& args) {
  return testing::RunCommand(std::string(VPRFILTER_CLI) + " " + args);
}

std::string Contents(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class ShardCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    model_ = testing::WriteRandomCaffeModel(tmp_.path(), testing::kTinyPrototxt, 11);
    traverse_ = testing::WriteNoisyTraverse(tmp_.path(), 11);
  }
  std::string Describer(const std::string& extra = "") const {
    return "--model " + model_.prototxt + " --weights " + model_.weights +
           " --layer relu2 --batch 2 --no-cache --quiet " + extra;
  }
  std::string Folder(const char* name) const { return (tmp_ / name).string(); }
  // Describes `folder` into the store `manifest` as `n` separate runs.
  void DescribeShards(const std::string& folder, const std::string& manifest, int n,
                      const std::string& flags) {
    for (int i = 0; i < n; ++i) {
      const auto r = RunCli(fmt::format("describe {} --images {} --out {} --shard {}/{}", flags,
                                        folder, manifest, i, n));
      ASSERT_EQ(r.exit_code, 0) << r.output;
      EXPECT_EQ(fs::exists(manifest), i == n - 1) << i;  // the last run completes it
    }
  }

  testing::TempDir tmp_;
  testing::TinyModelFiles model_;
  testing::TraverseFiles traverse_;
};

// The shards' rows, concatenated in shard order, are byte for byte the unsharded describe.
TEST_F(ShardCliTest, ShardsConcatenateToTheUnshardedDescriptors) {
  const std::string full = (tmp_ / "full.npy").string(), manifest = (tmp_ / "map.json").string();
  ASSERT_EQ(
      RunCli("describe " + Describer() + " --images " + Folder("reference") + " --out " + full)
          .exit_code,
      0);
  DescribeShards(Folder("reference"), manifest, 4, Describer());  // 6 batches of 2 over 4 runs
  const Tensor whole = ReadNpy(full);
  std::string concatenated;
  for (int i = 0; i < 4; ++i) {
    const Tensor shard = ReadNpy(ShardNpyPath(manifest, {i, 4}));
    concatenated +=
        std::string(reinterpret_cast<const char*>(shard.data()), shard.size() * sizeof(float));
  }
  EXPECT_EQ(concatenated,
            std::string(reinterpret_cast<const char*>(whole.data()), whole.size() * sizeof(float)));
  const DescriptorStore store = DescriptorStore::Open(manifest, {.verify_checksums = true});
  EXPECT_EQ(store.rows(), 11);
  EXPECT_EQ(store.names()[10], "img10.png");  // natural order
  EXPECT_EQ(store.source()["identity"]["layer"], "relu2");
  EXPECT_EQ(store.ReadAll().values(), whole.values());

  // SeqSLAM's pixel descriptors shard the same way (no model).
  const std::string pixels = (tmp_ / "pixels.npy").string();
  const std::string pixel_store = (tmp_ / "pixels.json").string();
  const std::string pixel_flags = "--descriptor seqslam-pixels --pixel-size 8x6 --batch 3 --quiet";
  ASSERT_EQ(
      RunCli("describe " + pixel_flags + " --images " + Folder("reference") + " --out " + pixels)
          .exit_code,
      0);
  DescribeShards(Folder("reference"), pixel_store, 5, pixel_flags);  // 4 batches: one empty shard
  EXPECT_EQ(DescriptorStore::Open(pixel_store).ReadAll().values(), ReadNpy(pixels).values());
}

// The summary of a shard run names the store it belongs to and both files it wrote.
TEST_F(ShardCliTest, ShardSummaryNamesTheStore) {
  const std::string manifest = (tmp_ / "map.json").string();
  std::string flags = Describer();
  flags.replace(flags.find(" --quiet"), 8, "");
  const auto r = RunCli(fmt::format("describe {} --images {} --out {} --shard 0/2", flags,
                                    Folder("reference"), manifest));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("wrote shard 0 of 2 of the descriptor store " + manifest + " ("),
            std::string::npos)
      << r.output;
  EXPECT_NE(
      r.output.find(ShardNpyPath(manifest, {0, 2}) + " and " + ShardManifestPath(manifest, {0, 2})),
      std::string::npos)
      << r.output;
}

TEST_F(ShardCliTest, BuildDatabaseFromAManifestEqualsFromTheFolder) {
  const std::string manifest = (tmp_ / "map.json").string();
  DescribeShards(Folder("reference"), manifest, 3, Describer());
  const std::string from_folder = (tmp_ / "folder.vpr").string();
  const std::string from_store = (tmp_ / "store.vpr").string();
  auto r = RunCli("build-database " + Describer() + " --images " + Folder("reference") + " --out " +
                  from_folder);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = RunCli("build-database --descriptors " + manifest + " --out " + from_store);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // The same descriptors, names, identity and describer: the same file, byte for byte.
  EXPECT_EQ(Contents(from_store), Contents(from_folder));
  // And `localize` opens it as it opens any database: each reference finds itself.
  r = RunCli("localize --database " + from_store + " --images " + Folder("reference") +
             " --quiet --out -");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::stringstream lines(r.output);
  int frame = 0;
  for (std::string line; std::getline(lines, line); ++frame) {
    EXPECT_EQ(nlohmann::json::parse(line)["best_name"], fmt::format("img{}.png", frame)) << line;
  }
  EXPECT_EQ(frame, 11);
}

TEST_F(ShardCliTest, EvaluateReadsManifestsAsItReadsNpyFiles) {
  const std::string refs = (tmp_ / "refs.json").string(), queries = (tmp_ / "q.json").string();
  DescribeShards(Folder("reference"), refs, 3, Describer());
  DescribeShards(Folder("query"), queries, 2, Describer());
  const std::string ref_npy = (tmp_ / "refs.npy").string(), q_npy = (tmp_ / "q.npy").string();
  ASSERT_EQ(
      RunCli("describe " + Describer() + " --images " + Folder("reference") + " --out " + ref_npy)
          .exit_code,
      0);
  ASSERT_EQ(RunCli("describe " + Describer() + " --images " + Folder("query") + " --out " + q_npy)
                .exit_code,
            0);
  const std::string subset = " --gt-tolerance 1 --queries 1:2:9 --out ";
  const auto a = RunCli("evaluate --query-desc " + q_npy + " --reference-desc " + ref_npy + subset +
                        Folder("from_npy"));
  const auto b = RunCli("evaluate --query-desc " + queries + " --reference-desc " + refs + subset +
                        Folder("from_store"));
  ASSERT_EQ(a.exit_code, 0) << a.output;
  ASSERT_EQ(b.exit_code, 0) << b.output;
  EXPECT_EQ(a.output, b.output);
  for (const char* file : {"pr_paper.csv", "pr_standard.csv"}) {
    EXPECT_EQ(Contents(Folder("from_npy") + "/" + file),
              Contents(Folder("from_store") + "/" + file))
        << file;
  }
  nlohmann::json sa = nlohmann::json::parse(Contents(Folder("from_npy") + "/summary.json"));
  nlohmann::json sb = nlohmann::json::parse(Contents(Folder("from_store") + "/summary.json"));
  sa["protocol"].erase("sources");
  sb["protocol"].erase("sources");
  EXPECT_EQ(sa, sb);

  // Descriptors made with a filter are another identity: never compared with unfiltered ones.
  const std::string filter = (tmp_ / "filter.json").string();
  std::ofstream(filter) << R"({"filter_layer": "relu2", "removed_channels": [1]})";
  const std::string filtered = (tmp_ / "filtered.json").string();
  DescribeShards(Folder("query"), filtered, 1, Describer("--filter " + filter));
  const auto c = RunCli("evaluate --query-desc " + filtered + " --reference-desc " + refs +
                        " --gt-tolerance 1");
  EXPECT_NE(c.exit_code, 0);
  EXPECT_NE(c.output.find("hold descriptors made differently"), std::string::npos) << c.output;
  EXPECT_NE(c.output.find("'identity.filter_layer' is \"relu2\""), std::string::npos) << c.output;
}

TEST_F(ShardCliTest, MergeShardsAndBadInput) {
  const std::string manifest = (tmp_ / "map.json").string();
  DescribeShards(Folder("reference"), manifest, 3, Describer());
  const std::string written = Contents(manifest);
  // Shards gathered from several machines: the manifest is written by merge-shards.
  fs::remove(manifest);
  auto r = RunCli("merge-shards --manifest " + manifest + " --shards 3");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(Contents(manifest), written);
  fs::remove(ShardManifestPath(manifest, {1, 3}));
  r = RunCli("merge-shards --manifest " + manifest + " --shards 3");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("1 of 3 shards are missing: " + ShardManifestPath(manifest, {1, 3})),
            std::string::npos)
      << r.output;

  const std::string images = " --images " + Folder("reference");
  r = RunCli("describe " + Describer() + images + " --out " + Folder("x.npy") + " --shard 0/2");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--out must name its manifest .json"), std::string::npos) << r.output;
  r = RunCli("describe " + Describer() + images + " --out " + Folder("x.json") + " --shard 2/2");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("shard '2/2'"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(ShardNpyPath(Folder("x.json"), {0, 2})));

  // A database needs CNN descriptors; --descriptors goes without --images and the model.
  const std::string pixels = Folder("pixels.json");
  DescribeShards(Folder("reference"), pixels, 1, "--descriptor seqslam-pixels --quiet");
  r = RunCli("build-database --descriptors " + pixels + " --out " + Folder("p.vpr"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("needs CNN descriptors"), std::string::npos) << r.output;
  r = RunCli("build-database --descriptors " + manifest + images + " --out " + Folder("p.vpr"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("excludes"), std::string::npos) << r.output;
  r = RunCli("build-database --descriptors " + Folder("none.json") + " --out " + Folder("p.vpr"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("none.json does not exist"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(Folder("p.vpr")));
}

}  // namespace
}  // namespace vprfilter
