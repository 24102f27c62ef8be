// PlaceDatabase: search equals the matching of `vprfilter match` (full matrix and blocked, ties
// included), the file round trip, and errors for truncated, tampered or foreign files.

#include "vprfilter/facade/place_database.h"

#include <gtest/gtest.h>
#include <openssl/sha.h>

#include <cstring>

#include <fstream>
#include <optional>
#include <random>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/evaluation/place_matching.h"
#include "vprfilter/matching/cosine_distance.h"
#include "vprfilter/matching/distance.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;

// References with exact duplicates, so that ties must be broken by the lower index.
Tensor ReferencesWithTies(int64_t n, int64_t d, uint64_t seed) {
  Tensor t = testing::RandomMatrix(n, d, seed);
  for (int64_t i = 5; i < n; i += 7) {
    std::copy_n(t.data() + (i - 3) * d, d, t.data() + i * d);
  }
  return t;
}

std::string FileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Appends the SHA-256 of everything before it, as a database file ends.
void AppendDigest(std::string& bytes) {
  unsigned char digest[SHA256_DIGEST_LENGTH];
  SHA256(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(), digest);
  bytes.append(reinterpret_cast<const char*>(digest), sizeof(digest));
}

std::vector<float> RowsOf(const PlaceDatabase& db) {
  return {db.descriptors(), db.descriptors() + db.size() * db.dim()};
}

DescriptorIdentity SomeIdentity(int64_t dim) {
  DescriptorIdentity id;
  id.model_name = "tiny";
  id.model_key = "weights:" + std::string(64, 'b');
  id.preprocessing = "32x32 crop=0,0,0,0 resize=lanczos";
  id.layer = "relu2";
  id.filter_layer = "relu1";
  id.removed_channels = {1, 4};
  id.dim = dim;
  return id;
}

TEST(PlaceDatabaseTest, SearchEqualsFullMatrixAndBlockedMatching) {
  const int64_t n = 300, d = 24, nq = 40, k = 7, window = 3;
  const Tensor references = ReferencesWithTies(n, d, 1);
  Tensor queries = testing::RandomMatrix(nq, d, 2);
  // Some queries equal a duplicated reference: exact ties at distance 0.
  for (int64_t q = 0; q < nq; q += 5)
    std::copy_n(references.data() + 12 * d, d, queries.data() + q * d);
  PlaceDatabase db(d);
  db.Add(references);
  PlaceSearchOptions options;
  options.k = k;
  options.window = window;
  options.block_size = 64;  // several blocks
  const PlaceSearchResult found = db.Search(queries.data(), nq, options);
  ASSERT_EQ(found.k, k);
  const std::vector<QueryMatch> full = MatchPlaces(CosineDistances(queries, references), window, k);
  TopMatchOptions blocked_options;
  blocked_options.k = k;
  blocked_options.window = window;
  const TopMatchResult blocked = BlockedTopMatches(queries, references, blocked_options);
  for (int64_t q = 0; q < nq; ++q) {
    for (int64_t j = 0; j < k; ++j) {
      EXPECT_EQ(found.indices[q * k + j], full[q].top[j]) << q << " " << j;
      EXPECT_EQ(found.indices[q * k + j], blocked.matches[q].top[j]) << q << " " << j;
      EXPECT_EQ(found.distances[q * k + j], blocked.matches[q].top_distances[j]);
      EXPECT_FLOAT_EQ(found.distances[q * k + j], full[q].top_distances[j]);
    }
    EXPECT_EQ(found.indices[q * k], full[q].best);
    EXPECT_DOUBLE_EQ(found.quality[q], blocked.matches[q].quality);
    EXPECT_NEAR(found.quality[q], full[q].quality, 1e-6);
  }
  // The duplicated reference 12 is also 12 + 3 = 15? No: rows 5, 12, 19, ... copy rows 2, 9,
  // 16, ...; the tie between 9 and 12 must go to 9, the lower index.
  EXPECT_EQ(found.indices[0], 9);
  EXPECT_EQ(found.indices[1], 12);
}

TEST(PlaceDatabaseTest, MatchKeepsTheFullMatrixWhenAsked) {
  const Tensor references = testing::RandomMatrix(50, 8, 3),
               queries = testing::RandomMatrix(6, 8, 4);
  PlaceDatabase db(8);
  db.Add(references);
  TopMatchOptions o;
  o.keep_distances = true;
  const TopMatchResult r = db.Match(queries, o);
  const Tensor expected = CosineDistances(queries, references);
  ASSERT_EQ(r.distances.shape(), expected.shape());
  for (int64_t i = 0; i < expected.size(); ++i) {
    EXPECT_NEAR(r.distances.data()[i], expected.data()[i], 1e-6);
  }
}

// seqslam-pixels databases are searched by SAD (PlaceSearchOptions::distance).
TEST(PlaceDatabaseTest, SadSearch) {
  const Tensor references = testing::RandomMatrix(40, 12, 8),
               queries = testing::RandomMatrix(3, 12, 9);
  PlaceDatabase db(12);
  db.Add(references);
  PlaceSearchOptions o;
  o.k = 4;
  o.distance = DistanceKind::kSad;
  const PlaceSearchResult r = db.Search(queries.data(), 3, o);
  const std::vector<QueryMatch> expected =
      MatchPlaces(SadDistances(queries, references), o.window, 4);
  for (int64_t q = 0; q < 3; ++q) {
    EXPECT_EQ(std::vector<int64_t>(r.indices.begin() + q * 4, r.indices.begin() + q * 4 + 4),
              expected[q].top);
    EXPECT_DOUBLE_EQ(r.quality[q], expected[q].quality);
  }
}

TEST(PlaceDatabaseTest, SaveLoadRoundTrip) {
  testing::TempDir tmp;
  const int64_t d = 10;
  PlaceDatabase db(d, SomeIdentity(d));
  db.Add(testing::RandomMatrix(13, d, 5), {});
  db.Add(testing::RandomMatrix(2, d, 6), {"a.jpg", "b é.jpg"});
  db.metadata()["images"] = "/data/refs";
  const std::string path = (tmp / "db.vpr").string();
  db.Save(path);
  const PlaceDatabase back = PlaceDatabase::Load(path);
  EXPECT_EQ(back.size(), 15);
  EXPECT_EQ(back.dim(), d);
  EXPECT_EQ(back.names(), db.names());
  EXPECT_EQ(back.names()[3], "3");
  EXPECT_EQ(back.names()[14], "b é.jpg");
  EXPECT_EQ(RowsOf(back), RowsOf(db));
  EXPECT_EQ(back.identity().Difference(db.identity()), "");
  EXPECT_EQ(back.metadata()["images"], "/data/refs");
  for (const auto& entry : fs::directory_iterator(tmp.path())) {
    EXPECT_EQ(entry.path().filename(), "db.vpr");  // no temporary left behind
  }
}

TEST(PlaceDatabaseTest, DamagedFilesAreRefused) {
  testing::TempDir tmp;
  PlaceDatabase db(4, SomeIdentity(4));
  db.Add(testing::RandomMatrix(9, 4, 7));
  const std::string path = (tmp / "db.vpr").string();
  db.Save(path);
  std::string bytes = FileBytes(path);
  const auto write = [&](const std::string& name, const std::string& content) {
    const std::string p = (tmp / name).string();
    std::ofstream(p, std::ios::binary) << content;
    return p;
  };
  const std::string truncated = write("truncated.vpr", bytes.substr(0, bytes.size() - 40));
  EXPECT_NE(testing::ErrorMessageOf([&] { PlaceDatabase::Load(truncated); }).find("truncated"),
            std::string::npos);
  std::string tampered_bytes = bytes;
  tampered_bytes[bytes.size() - 50] ^= 0x01;  // one bit of one descriptor
  const std::string tampered = write("tampered.vpr", tampered_bytes);
  const std::string message = testing::ErrorMessageOf([&] { PlaceDatabase::Load(tampered); });
  EXPECT_NE(message.find("corrupt"), std::string::npos) << message;
  EXPECT_NE(message.find("tampered.vpr"), std::string::npos) << message;
  std::string wrong_magic = bytes;
  wrong_magic[0] = 'X';
  EXPECT_NE(testing::ErrorMessageOf([&] {
              PlaceDatabase::Load(write("magic.vpr", wrong_magic));
            }).find("not a vprfilter place database"),
            std::string::npos);
  std::string version = bytes;
  version[8] = 9;  // newer than this build
  EXPECT_NE(testing::ErrorMessageOf([&] {
              PlaceDatabase::Load(write("version.vpr", version));
            }).find("format version 9"),
            std::string::npos);
  std::string huge_header = bytes;
  huge_header[23] = 0x7f;  // header length near 2^63: refused before allocating
  EXPECT_NE(testing::ErrorMessageOf([&] {
              PlaceDatabase::Load(write("huge.vpr", huge_header));
            }).find("truncated or corrupt"),
            std::string::npos);
  EXPECT_NE(testing::ErrorMessageOf([&] {
              PlaceDatabase::Load((tmp / "missing.vpr").string());
            }).find("does not exist"),
            std::string::npos);
}

TEST(PlaceDatabaseTest, IndexRoundTripAndTampering) {
  testing::TempDir tmp;
  const int64_t n = 3000, d = 32, nq = 40;
  PlaceDatabase db(d, SomeIdentity(d));
  db.Add(ReferencesWithTies(n, d, 11));
  PlaceIndexOptions build;
  build.factory = "IVF16,PQ8";
  build.train_size = 2000;
  db.BuildIndex(build);
  ASSERT_NE(db.index(), nullptr);
  const Tensor queries = testing::RandomMatrix(nq, d, 12);
  PlaceSearchOptions options;
  options.index.nprobe = 4;
  const PlaceSearchResult before = db.Search(queries.data(), nq, options);
  const std::string path = (tmp / "db.vpr").string();
  db.Save(path);
  const PlaceDatabase back = PlaceDatabase::Load(path);
  ASSERT_NE(back.index(), nullptr);
  EXPECT_EQ(back.index()->info().at("factory"), "IVF16,PQ8");
  EXPECT_EQ(back.index()->info().at("train_size"), 2000);
  EXPECT_EQ(back.index()->size(), n);
  const PlaceSearchResult after = back.Search(queries.data(), nq, options);
  EXPECT_EQ(after.indices, before.indices);
  EXPECT_EQ(after.distances, before.distances);
  EXPECT_EQ(after.quality, before.quality);

  std::string bytes = FileBytes(path);
  bytes[bytes.size() - 32 - 100] ^= 0x10;  // one bit of the index
  const std::string tampered = (tmp / "tampered.vpr").string();
  std::ofstream(tampered, std::ios::binary) << bytes;
  const std::string message = testing::ErrorMessageOf([&] { PlaceDatabase::Load(tampered); });
  EXPECT_NE(message.find("corrupt"), std::string::npos) << message;
}

// References added after the index was built go into it too; a copy made before keeps its own
// index. With every list probed and searched for the farthest reference, the grown index gives the
// exact matches of the whole map.
TEST(PlaceDatabaseTest, AddingToADatabaseWithAnIndexGrowsTheIndex) {
  const int64_t n = 1200, d = 24, nq = 30;
  const Tensor all = ReferencesWithTies(n, d, 21);
  const Tensor first({n / 2, d}, std::vector<float>(all.data(), all.data() + n / 2 * d));
  const Tensor second({n / 2, d}, std::vector<float>(all.data() + n / 2 * d, all.data() + n * d));
  PlaceDatabase db(d, SomeIdentity(d));
  db.Add(first);
  PlaceIndexOptions build;
  build.factory = "IVF4,Flat";
  db.BuildIndex(build);
  const PlaceDatabase before = db;
  db.Add(second);
  ASSERT_NE(db.index(), nullptr);
  EXPECT_EQ(db.index()->size(), n);
  EXPECT_EQ(before.index()->size(), n / 2);
  PlaceDatabase exact(d, SomeIdentity(d));
  exact.Add(all);
  const Tensor queries = testing::RandomMatrix(nq, d, 22);
  PlaceSearchOptions options;
  options.index.nprobe = 4;
  options.index.far_lists = 4;
  const PlaceSearchResult a = db.Search(queries.data(), nq, options);
  const PlaceSearchResult e = exact.Search(queries.data(), nq, options);
  EXPECT_EQ(a.indices, e.indices);
  for (size_t i = 0; i < e.quality.size(); ++i) {
    EXPECT_NEAR(a.quality[i], e.quality[i], 1e-3 * std::max(1.0, std::abs(e.quality[i])));
  }
}

// A loaded database reads its rows from the mapped file: they stay valid in copies after the
// original is gone and after the file is replaced by a newer save (rename keeps the old inode);
// Add makes them its own first, and the saved result holds old and new rows.
TEST(PlaceDatabaseTest, LoadedDatabaseUsesTheMappedFile) {
  testing::TempDir tmp;
  const int64_t d = 12;
  PlaceDatabase db(d, SomeIdentity(d));
  db.Add(testing::RandomMatrix(40, d, 31));
  const std::string path = (tmp / "db.vpr").string();
  db.Save(path);
  const Tensor queries = testing::RandomMatrix(5, d, 32);
  const PlaceSearchResult expected = db.Search(queries.data(), 5);
  std::optional<PlaceDatabase> copy;
  {
    const PlaceDatabase loaded = PlaceDatabase::Load(path);
    copy = loaded;
  }
  PlaceDatabase other(d, SomeIdentity(d));
  other.Add(testing::RandomMatrix(3, d, 33));
  other.Save(path);  // replaces the file the copy maps
  EXPECT_EQ(RowsOf(*copy), RowsOf(db));
  const PlaceSearchResult found = copy->Search(queries.data(), 5);
  EXPECT_EQ(found.indices, expected.indices);
  EXPECT_EQ(found.distances, expected.distances);
  EXPECT_EQ(found.quality, expected.quality);
  const Tensor more = testing::RandomMatrix(2, d, 34);
  copy->Add(more);
  ASSERT_EQ(copy->size(), 42);
  const std::string grown = (tmp / "grown.vpr").string();
  copy->Save(grown);
  std::vector<float> rows = RowsOf(db);
  rows.insert(rows.end(), more.data(), more.data() + more.size());
  EXPECT_EQ(RowsOf(PlaceDatabase::Load(grown)), rows);
}

// A version 1 file (before indexes: no index fields, nothing after the descriptors) still loads.
TEST(PlaceDatabaseTest, VersionOneFilesLoad) {
  testing::TempDir tmp;
  PlaceDatabase db(4, SomeIdentity(4));
  db.Add(testing::RandomMatrix(9, 4, 7));
  const std::string path = (tmp / "v2.vpr").string();
  db.Save(path);
  std::string bytes = FileBytes(path);
  uint64_t header_length = 0;
  std::memcpy(&header_length, bytes.data() + 16, 8);
  nlohmann::json header = nlohmann::json::parse(bytes.substr(24, header_length));
  ASSERT_TRUE(header.at("index").is_null());
  header.erase("index");
  header.erase("index_bytes");
  const std::string text = header.dump();
  const uint64_t length = text.size();
  std::string v1 = bytes.substr(0, 24);
  const uint32_t version = 1;
  std::memcpy(v1.data() + 8, &version, 4);
  std::memcpy(v1.data() + 16, &length, 8);
  v1 += text;
  v1 += std::string((64 - (24 + length) % 64) % 64, '\0');
  v1 += bytes.substr(bytes.size() - 32 - 9 * 4 * 4, 9 * 4 * 4);  // the descriptors
  AppendDigest(v1);
  const std::string old = (tmp / "v1.vpr").string();
  std::ofstream(old, std::ios::binary) << v1;
  const PlaceDatabase back = PlaceDatabase::Load(old);
  EXPECT_EQ(back.index(), nullptr);
  EXPECT_EQ(RowsOf(back), RowsOf(db));
  EXPECT_EQ(back.names(), db.names());
}

// A well-formed file whose index was built over descriptors of another length (a spliced file
// with a valid checksum) is refused on loading, not at the first search.
TEST(PlaceDatabaseTest, IndexOfAnotherLengthIsRefused) {
  testing::TempDir tmp;
  const auto saved = [&](int64_t d, const std::string& name) {
    PlaceDatabase db(d, SomeIdentity(d));
    db.Add(testing::RandomMatrix(200, d, 5));
    PlaceIndexOptions build;
    build.factory = "IVF4,Flat";
    db.BuildIndex(build);
    const std::string path = (tmp / name).string();
    db.Save(path);
    return FileBytes(path);
  };
  const auto header_of = [](const std::string& bytes) {
    uint64_t length = 0;
    std::memcpy(&length, bytes.data() + 16, 8);
    return std::make_pair(nlohmann::json::parse(bytes.substr(24, length)), length);
  };
  const std::string narrow = saved(8, "narrow.vpr"), wide = saved(16, "wide.vpr");
  auto [header, length] = header_of(narrow);
  const auto [wide_header, wide_length] = header_of(wide);
  const uint64_t wide_index = wide_header.at("index_bytes").get<uint64_t>();
  const std::string index = wide.substr(wide.size() - 32 - wide_index, wide_index);
  const uint64_t data_start = 24 + length + (64 - (24 + length) % 64) % 64;
  const std::string descriptors = narrow.substr(data_start, 200 * 8 * 4);
  header["index_bytes"] = wide_index;
  header["index"] = wide_header.at("index");
  const std::string text = header.dump();
  const uint64_t text_length = text.size();
  std::string spliced = narrow.substr(0, 24);
  std::memcpy(spliced.data() + 16, &text_length, 8);
  spliced += text;
  spliced += std::string((64 - (24 + text_length) % 64) % 64, '\0');
  spliced += descriptors + index;
  AppendDigest(spliced);
  const std::string path = (tmp / "spliced.vpr").string();
  std::ofstream(path, std::ios::binary) << spliced;
  const std::string message = testing::ErrorMessageOf([&] { PlaceDatabase::Load(path); });
  EXPECT_NE(message.find("spliced.vpr"), std::string::npos) << message;
  EXPECT_NE(message.find("of length 16, the database 200 of length 8"), std::string::npos)
      << message;
}

TEST(PlaceDatabaseTest, ForeignIdentityIsAnError) {
  PlaceDatabase db(4, SomeIdentity(4));
  DescriptorIdentity other = SomeIdentity(4);
  EXPECT_NO_THROW(db.CheckCompatible(other, "db.vpr"));
  other.removed_channels = {1};
  EXPECT_NE(testing::ErrorMessageOf([&] { db.CheckCompatible(other, "db.vpr"); }).find("filter"),
            std::string::npos);
  other = SomeIdentity(4);
  other.layer = "relu1";
  EXPECT_NE(testing::ErrorMessageOf([&] { db.CheckCompatible(other, "db.vpr"); }).find("layer"),
            std::string::npos);
  other = SomeIdentity(4);
  other.model_key = "weights:" + std::string(64, 'c');
  EXPECT_NE(testing::ErrorMessageOf([&] { db.CheckCompatible(other, "db.vpr"); }).find("model"),
            std::string::npos);
}

TEST(PlaceDatabaseTest, BadInputNamesTheProblem) {
  PlaceDatabase db(3);
  const std::vector<float> rows = {1, 2, 3, 4, 5, 6};
  EXPECT_NE(
      testing::ErrorMessageOf([&] { db.Add(rows.data(), 2, {"only one"}); }).find("1 names for 2"),
      std::string::npos);
  const std::vector<float> nan = {1, NAN, 3};
  EXPECT_NE(testing::ErrorMessageOf([&] { db.Add(nan.data(), 1); }).find("not finite"),
            std::string::npos);
  EXPECT_NE(testing::ErrorMessageOf([&] { db.Search(rows.data(), 1); }).find("empty"),
            std::string::npos);
  db.Add(rows.data(), 2);
  PlaceSearchOptions o;
  o.k = 0;
  EXPECT_NE(
      testing::ErrorMessageOf([&] { db.Search(rows.data(), 1, o); }).find("PlaceSearchOptions::k"),
      std::string::npos);
  o = PlaceSearchOptions{};
  o.window = -1;
  EXPECT_NE(testing::ErrorMessageOf([&] {
              db.Search(rows.data(), 1, o);
            }).find("PlaceSearchOptions::window"),
            std::string::npos);
  // k larger than the database: all references.
  EXPECT_EQ(db.Search(rows.data(), 1).k, 2);
  EXPECT_NE(testing::ErrorMessageOf([] { PlaceDatabase(0); }).find("dim"), std::string::npos);
}

}  // namespace
}  // namespace vprfilter
