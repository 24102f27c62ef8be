#include "vprfilter/descriptors/descriptor_store.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/matching/top_matches.h"
#include "vprfilter/parallel/distribute.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using testing::ErrorMessageOf;
using ::testing::HasSubstr;

TEST(ShardRows, ContiguousWholeBatchesTilingTheRows) {
  for (const int64_t total : {0, 1, 7, 16, 17, 100}) {
    for (const int64_t batch : {1, 4, 16}) {
      for (const int64_t n : {1, 2, 3, 5, 8}) {
        int64_t next = 0;
        for (int64_t i = 0; i < n; ++i) {
          const RowRange r = ShardRows(total, batch, {i, n});
          EXPECT_EQ(r.first, next) << total << " " << batch << " " << i << "/" << n;
          // Every shard but the one holding the last row is whole batches.
          if (r.first + r.count < total) {
            EXPECT_EQ(r.count % batch, 0);
          }
          next += r.count;
        }
        EXPECT_EQ(next, total);
      }
    }
  }
  // 13 batches of 16 over 3 shards: 5, 4 and 4 batches (the last one partial), as 3 MPI ranks.
  EXPECT_EQ(ShardRows(200, 16, {1, 3}).first, 80);
  EXPECT_EQ(ShardRows(200, 16, {2, 3}).count, 56);
  for (int64_t i = 0; i < 3; ++i) {
    const ItemBlock rank = BlockOfRank(200, 16, static_cast<int>(i), 3);
    EXPECT_EQ(ShardRows(200, 16, {i, 3}).first, static_cast<int64_t>(rank.begin));
  }
}

TEST(ShardSpec, ParsesIOfNAndNamesBadText) {
  const ShardSpec s = ParseShardSpec("2/5");
  EXPECT_EQ(s.index, 2);
  EXPECT_EQ(s.count, 5);
  for (const char* bad : {"5/5", "-1/3", "1/0", "1", "1/2x", "a/b", ""}) {
    EXPECT_THAT(ErrorMessageOf([&] { ParseShardSpec(bad); }), HasSubstr(std::string("'") + bad))
        << bad;
  }
  EXPECT_EQ(ShardNpyPath("/d/map.json", {1, 4}), "/d/map.shard-1-of-4.npy");
  EXPECT_EQ(ShardManifestPath("/d/map.json", {1, 4}), "/d/map.shard-1-of-4.json");
  EXPECT_THAT(ErrorMessageOf([] { ShardNpyPath("map.npy", {0, 1}); }), HasSubstr("map.npy"));
}

// A store of `rows` x 3 descriptors (row r = r, r + 0.5, -r) in `n` shards of whole batches of 2.
class DescriptorStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    manifest_ = (dir_ / "map.json").string();
    info_.dim = 3;
    info_.batch_size = 2;
    for (int i = 0; i < 11; ++i) info_.names.push_back("img" + std::to_string(i) + ".png");
    info_.source = {{"descriptor", "cnn"}, {"identity", {{"layer", "relu2"}, {"dim", 3}}}};
    info_.provenance = {{"images", "/somewhere"}};
    all_ = Tensor({11, 3});
    for (int64_t r = 0; r < 11; ++r) {
      all_.data()[r * 3] = static_cast<float>(r);
      all_.data()[r * 3 + 1] = r + 0.5f;
      all_.data()[r * 3 + 2] = -static_cast<float>(r);
    }
  }
  Tensor Rows(const RowRange& r) const {
    return Tensor({r.count, 3}, std::vector<float>(all_.data() + r.first * 3,
                                                   all_.data() + (r.first + r.count) * 3));
  }
  void WriteShard(const ShardSpec& s, const DescriptorStoreInfo& info) {
    WriteDescriptorShard(manifest_, s, info, Rows(ShardRows(11, info.batch_size, s)));
  }
  void WriteAll(int64_t n) {
    for (int64_t i = 0; i < n; ++i) WriteShard({i, n}, info_);
  }
  // Rewrites a shard manifest after `edit`.
  void EditShardManifest(const ShardSpec& s, const std::function<void(nlohmann::json&)>& edit) {
    const std::string path = ShardManifestPath(manifest_, s);
    nlohmann::json doc = ReadJsonObject(path, "shard manifest");
    edit(doc);
    std::ofstream(path) << doc.dump();
  }

  testing::TempDir dir_;
  std::string manifest_;
  DescriptorStoreInfo info_;
  Tensor all_;
};

TEST_F(DescriptorStoreTest, ShardsMapToTheConcatenatedRows) {
  // 6 batches over 4 shards: 2, 2, 1 and 1 batches; the manifest appears with the last shard.
  for (int64_t i = 0; i < 4; ++i) {
    EXPECT_FALSE(fs::exists(manifest_));
    WriteShard({i, 4}, info_);
    const std::vector<int64_t> missing = CompleteDescriptorManifest(manifest_, 4);
    EXPECT_EQ(missing.size(), static_cast<size_t>(3 - i));
  }
  ASSERT_TRUE(fs::exists(manifest_));
  const DescriptorStore store = DescriptorStore::Open(manifest_, {.verify_checksums = true});
  EXPECT_EQ(store.rows(), 11);
  EXPECT_EQ(store.dim(), 3);
  EXPECT_EQ(store.names(), info_.names);
  EXPECT_EQ(store.source(), info_.source);
  EXPECT_EQ(store.provenance(), info_.provenance);
  ASSERT_EQ(store.shards().size(), 4u);
  EXPECT_EQ(store.shards()[1].first, 4);
  EXPECT_EQ(store.shards()[1].rows, 4);
  // The shard data are the mapped file's bytes, not a copy: equal to what ReadNpy reads.
  const Tensor second = ReadNpy(store.shards()[1].path);
  EXPECT_EQ(std::memcmp(store.shards()[1].data, second.data(), 12 * sizeof(float)), 0);
  const Tensor everything = store.ReadAll();
  EXPECT_EQ(everything.values(), all_.values());
  const Tensor picked = store.ReadRows({10, 0, 5, 2});
  EXPECT_EQ(picked.values(),
            (std::vector<float>{10, 10.5f, -10, 0, 0.5f, 0, 5, 5.5f, -5, 2, 2.5f, -2}));
  EXPECT_THAT(ErrorMessageOf([&] { store.ReadRows({11}); }), HasSubstr("row 11"));
}

TEST_F(DescriptorStoreTest, EmptyShardsWhenThereAreFewerBatchesThanShards) {
  WriteAll(8);  // 6 batches
  ASSERT_TRUE(CompleteDescriptorManifest(manifest_, 8).empty());
  const DescriptorStore store = DescriptorStore::Open(manifest_);
  int empty = 0;
  for (const DescriptorShard& s : store.shards()) empty += s.rows == 0;
  EXPECT_EQ(empty, 2);
  EXPECT_EQ(store.ReadAll().values(), all_.values());
  EXPECT_EQ(store.ReadRows({1, 2, 9}).values()[6], 9.0f);
}

TEST_F(DescriptorStoreTest, MappedMatchingEqualsInMemoryMatching) {
  WriteAll(3);
  ASSERT_TRUE(CompleteDescriptorManifest(manifest_, 3).empty());
  const DescriptorStore store = DescriptorStore::Open(manifest_);
  ReferenceRows rows(store.dim());
  for (const DescriptorShard& s : store.shards()) rows.Append(s.data, s.rows);
  const Tensor queries = testing::RandomMatrix(4, 3, 5);
  TopMatchOptions options;
  options.k = 4;
  options.window = 1;
  options.block_size = 3;  // blocks spanning two shards
  options.keep_distances = true;
  const TopMatchResult mapped = BlockedTopMatches(queries, rows, options);
  const TopMatchResult memory = BlockedTopMatches(queries, all_, options);
  EXPECT_EQ(mapped.distances.values(), memory.distances.values());
  for (size_t q = 0; q < memory.matches.size(); ++q) {
    EXPECT_EQ(mapped.matches[q].top, memory.matches[q].top);
    EXPECT_EQ(mapped.matches[q].quality, memory.matches[q].quality);
  }
}

TEST_F(DescriptorStoreTest, MissingShardsAreListedAndTheManifestIsNotWritten) {
  WriteShard({0, 3}, info_);
  WriteShard({2, 3}, info_);
  EXPECT_EQ(CompleteDescriptorManifest(manifest_, 3), (std::vector<int64_t>{1}));
  EXPECT_FALSE(fs::exists(manifest_));
  EXPECT_THAT(ErrorMessageOf([&] { DescriptorStore::Open(manifest_); }),
              HasSubstr(manifest_ + " does not exist"));
}

TEST_F(DescriptorStoreTest, ShardsThatDisagreeAreNamed) {
  WriteAll(3);
  DescriptorStoreInfo other = info_;
  other.source["identity"]["layer"] = "relu3";
  WriteShard({1, 3}, other);
  const std::string message = ErrorMessageOf([&] { CompleteDescriptorManifest(manifest_, 3); });
  EXPECT_THAT(message, HasSubstr("map.shard-1-of-3.json does not belong"));
  EXPECT_THAT(message, HasSubstr("'source.identity.layer' is \"relu3\""));
  EXPECT_FALSE(fs::exists(manifest_));

  WriteShard({1, 3}, info_);
  other = info_;
  other.names[10] = "elsewhere.png";  // another folder listing
  WriteShard({2, 3}, other);
  EXPECT_THAT(ErrorMessageOf([&] { CompleteDescriptorManifest(manifest_, 3); }),
              HasSubstr("map.shard-2-of-3.json does not belong with the other shards: "
                        "'names_sha256'"));
  WriteShard({2, 3}, info_);
  ASSERT_TRUE(CompleteDescriptorManifest(manifest_, 3).empty());
  // A shard of another N, renamed into place.
  WriteShard({0, 2}, info_);
  fs::copy_file(ShardManifestPath(manifest_, {0, 2}), ShardManifestPath(manifest_, {0, 3}),
                fs::copy_options::overwrite_existing);
  EXPECT_THAT(ErrorMessageOf([&] { CompleteDescriptorManifest(manifest_, 3); }),
              HasSubstr("map.shard-0-of-3.json: 'num_shards' is 2, but the file name says 3"));
}

TEST_F(DescriptorStoreTest, OverlapsAndGapsAreNamed) {
  WriteAll(3);
  EditShardManifest({1, 3}, [](nlohmann::json& d) { d["shard"]["first"] = 2; });
  EXPECT_THAT(ErrorMessageOf([&] { CompleteDescriptorManifest(manifest_, 3); }),
              HasSubstr("map.shard-1-of-3.json: its rows start at 2, but the shards before it end "
                        "at 4 (an overlap)"));
  EditShardManifest({1, 3}, [](nlohmann::json& d) { d["shard"]["first"] = 6; });
  EXPECT_THAT(ErrorMessageOf([&] { CompleteDescriptorManifest(manifest_, 3); }),
              HasSubstr("(a gap)"));
  EditShardManifest({1, 3}, [](nlohmann::json& d) { d["num_shards"] = 4; });
  EXPECT_THAT(ErrorMessageOf([&] { CompleteDescriptorManifest(manifest_, 3); }),
              HasSubstr("map.shard-1-of-3.json: 'num_shards' is 4"));
}

TEST_F(DescriptorStoreTest, DamagedShardFilesAreNamed) {
  WriteAll(2);
  ASSERT_TRUE(CompleteDescriptorManifest(manifest_, 2).empty());
  const std::string npy = ShardNpyPath(manifest_, {1, 2});
  const auto size = fs::file_size(npy);
  // Truncated: the header promises more rows than the file holds.
  fs::resize_file(npy, size - 4);
  EXPECT_THAT(ErrorMessageOf([&] { DescriptorStore::Open(manifest_); }),
              HasSubstr(npy + " is truncated"));
  // Missing.
  fs::remove(npy);
  EXPECT_THAT(ErrorMessageOf([&] { DescriptorStore::Open(manifest_); }),
              HasSubstr("shard file " + npy + " is missing"));
  // Another dtype or shape in its place.
  WriteNpy(npy, Tensor({5, 2}));
  EXPECT_THAT(ErrorMessageOf([&] { DescriptorStore::Open(manifest_); }),
              HasSubstr(npy + ": shape 5x2 differs from the 5 x 3"));
  // Same size, changed bytes: found by the checksum only.
  WriteShard({1, 2}, info_);
  {
    std::fstream f(npy, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(-1, std::ios::end);
    f.put('\x7f');
  }
  EXPECT_NO_THROW(DescriptorStore::Open(manifest_));
  EXPECT_THAT(ErrorMessageOf([&] { DescriptorStore::Open(manifest_, {.verify_checksums = true}); }),
              HasSubstr(npy + ": SHA-256 differs"));
  // A manifest that is not one.
  std::ofstream(manifest_) << R"({"format": "something-else", "version": 1})";
  EXPECT_THAT(ErrorMessageOf([&] { DescriptorStore::Open(manifest_); }),
              HasSubstr(manifest_ + ": 'format' is 'something-else'"));
}

}  // namespace
}  // namespace vprfilter
