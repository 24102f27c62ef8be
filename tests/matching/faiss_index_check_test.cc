// The check of a FAISS index read from a file (src/matching/faiss_index_check.cc): every kind
// vprfilter builds loads back and searches the same; corrupt ids, graph neighbours and codebook
// sizes are refused by PlaceIndex::Deserialize before anything is searched (the first was found
// by fuzz_database: a list id of 2.4e18 reached the exact re-ranking); kinds the check does not
// cover are refused when building.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/matching/place_index.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;

std::string DeserializeError(const std::vector<uint8_t>& bytes, const PlaceIndex& index) {
  try {
    PlaceIndex::Deserialize(bytes, index.info(), "db.vprdb");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

template <typename T>
T Get(const std::vector<uint8_t>& bytes, size_t at) {
  T value;
  std::memcpy(&value, bytes.data() + at, sizeof(T));
  return value;
}

template <typename T>
void Put(std::vector<uint8_t>& bytes, size_t at, T value) {
  std::memcpy(bytes.data() + at, &value, sizeof(T));
}

PlaceIndex Build(const Tensor& references, const std::string& factory, int64_t pca_dim = 0) {
  PlaceIndexOptions options;
  options.factory = factory;
  options.pca_dim = pca_dim;
  return PlaceIndex::Build(references, options);
}

TEST(FaissIndexCheck, EveryCheckedKindLoadsBackAndSearchesTheSame) {
  const Tensor references = testing::RandomMatrix(300, 8, 3);
  const Tensor queries = testing::RandomMatrix(20, 8, 4);
  struct Case {
    std::string factory;
    int64_t pca_dim;
  };
  for (const Case& c : std::vector<Case>{{"IVF4,Flat", 0},
                                         {"IVF4,PQ4x4", 0},
                                         {"IVF4,SQ8", 0},
                                         {"IVF2,SQfp16", 4},
                                         {"HNSW8", 0},
                                         {"HNSW8,SQ4", 0},
                                         {"PQ2x4", 0},
                                         {"OPQ2,IVF2,PQ2x4", 0},
                                         {"L2norm,IVF2,Flat", 0}}) {
    SCOPED_TRACE(c.factory);
    // 300 references are far fewer than FAISS's k-means wants per centroid: it would warn on
    // stderr, but the library prints nothing.
    ::testing::internal::CaptureStderr();
    const PlaceIndex index = Build(references, c.factory, c.pca_dim);
    EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
    const PlaceIndex copy = PlaceIndex::Deserialize(index.Serialize(), index.info(), "db.vprdb");
    const PlaceIndex::Candidates a = index.Search(queries.data(), 20, 5, {});
    const PlaceIndex::Candidates b = copy.Search(queries.data(), 20, 5, {});
    EXPECT_EQ(a.nearest, b.nearest);
    EXPECT_EQ(a.far, b.far);
  }
}

// ArrayInvertedLists are written last, each list's codes then its ids: the file ends with the
// last id of the last non-empty list.
TEST(FaissIndexCheck, AnIvfListIdOutsideTheReferencesIsRefused) {
  const Tensor references = testing::RandomMatrix(64, 8, 5);
  const PlaceIndex index = Build(references, "IVF2,Flat");
  std::vector<uint8_t> bytes = index.Serialize();
  Put<int64_t>(bytes, bytes.size() - 8, 1000);
  EXPECT_THAT(DeserializeError(bytes, index),
              HasSubstr("db.vprdb: its FAISS index is corrupt: the index list 1 holds reference "
                        "id 1000, outside [0, 64)"));
  Put<int64_t>(bytes, bytes.size() - 8, -3);
  EXPECT_THAT(DeserializeError(bytes, index), HasSubstr("holds reference id -3"));
}

// IndexHNSWFlat: "IHNf", the index header (33 bytes), then the graph's vectors (count, values):
// assign_probas (double), cum_nneighbor_per_level (int), levels (int), offsets (size_t),
// neighbors (int32), then entry_point and max_level (int32).
struct HnswLayout {
  size_t neighbors_count_at, neighbors_at, entry_point_at;
};

HnswLayout LayoutOf(const std::vector<uint8_t>& bytes) {
  size_t at = 4 + 33;
  for (const size_t element : {sizeof(double), sizeof(int), sizeof(int), sizeof(size_t)}) {
    at += 8 + Get<uint64_t>(bytes, at) * element;
  }
  const size_t count = Get<uint64_t>(bytes, at);
  return {at, at + 8, at + 8 + count * sizeof(int32_t)};
}

TEST(FaissIndexCheck, AnHnswNeighbourOrEntryPointOutsideTheGraphIsRefused) {
  const Tensor references = testing::RandomMatrix(64, 8, 6);
  const PlaceIndex index = Build(references, "HNSW8");
  const std::vector<uint8_t> good = index.Serialize();
  ASSERT_EQ(std::string(good.begin(), good.begin() + 4), "IHNf");
  const HnswLayout layout = LayoutOf(good);
  ASSERT_EQ(Get<uint64_t>(good, layout.neighbors_count_at) % 16, 0u);  // 2 x 8 links per node

  std::vector<uint8_t> bytes = good;
  Put<int32_t>(bytes, layout.neighbors_at, 69);
  EXPECT_THAT(DeserializeError(bytes, index),
              HasSubstr("the index's graph gives node 0 the neighbour 69 at level 0"));
  bytes = good;
  Put<int32_t>(bytes, layout.entry_point_at, 64);
  EXPECT_THAT(DeserializeError(bytes, index), HasSubstr("the index's graph enters at node 64"));
  bytes = good;
  Put<uint64_t>(bytes, layout.neighbors_count_at, 0);  // the offsets then point past the links
  EXPECT_THAT(DeserializeError(bytes, index), HasSubstr("db.vprdb: "));
}

// The product quantizer is written as d, M, nbits (size_t each) and its centroids (count,
// floats): 5 bits would need twice the centroids the file holds. FAISS would compute the IVF-PQ
// table from them while reading; the check comes first.
TEST(FaissIndexCheck, ACodebookSmallerThanItsBitsNeedIsRefused) {
  const Tensor references = testing::RandomMatrix(300, 8, 7);
  const PlaceIndex index = Build(references, "IVF2,PQ4x4");
  std::vector<uint8_t> bytes = index.Serialize();
  const std::vector<uint64_t> pattern = {8, 4, 4, 8 * 16};
  size_t found = 0, at = 0;
  for (size_t i = 0; i + 32 <= bytes.size(); ++i) {
    if (std::memcmp(bytes.data() + i, pattern.data(), 32) == 0) ++found, at = i;
  }
  ASSERT_EQ(found, 1u);
  Put<uint64_t>(bytes, at + 16, 5);
  EXPECT_THAT(DeserializeError(bytes, index),
              HasSubstr("db.vprdb: its FAISS index is corrupt at byte 724: 128 PQ centroid values "
                        "where 8 x 32 are needed"));
  // 64 bits would make FAISS shift 1 by 64 (ksub) before any size is compared.
  Put<uint64_t>(bytes, at + 16, 64);
  EXPECT_THAT(DeserializeError(bytes, index),
              HasSubstr("PQ codes of 64 bits per part (vprfilter reads 1 to 8)"));
}

size_t FindFourCC(const std::vector<uint8_t>& bytes, const char* code) {
  size_t found = 0, at = 0;
  for (size_t i = 0; i + 4 <= bytes.size(); ++i) {
    if (std::memcmp(bytes.data() + i, code, 4) == 0) ++found, at = i;
  }
  EXPECT_EQ(found, 1u) << code;
  return at;
}

// Found by fuzz_database: FAISS sizes its inverted lists from the count stored with them, before
// anything confirms it (an allocation of 2^55 bytes). Counts are checked against the quantizer's
// centroids and the bytes that follow before FAISS reads the file.
TEST(FaissIndexCheck, CountsBeyondTheFileAreRefusedBeforeFaissReadsThem) {
  const Tensor references = testing::RandomMatrix(64, 8, 10);
  const PlaceIndex ivf = Build(references, "IVF2,Flat");
  std::vector<uint8_t> bytes = ivf.Serialize();
  Put<uint64_t>(bytes, FindFourCC(bytes, "ilar") + 4, uint64_t{1} << 50);
  EXPECT_THAT(DeserializeError(bytes, ivf),
              HasSubstr("1125899906842624 inverted lists of 32-byte codes for 2 of 32"));

  const PlaceIndex hnsw = Build(references, "HNSW8");
  bytes = hnsw.Serialize();
  const HnswLayout layout = LayoutOf(bytes);
  Put<uint64_t>(bytes, layout.neighbors_count_at, uint64_t{1} << 39);
  EXPECT_THAT(DeserializeError(bytes, hnsw),
              HasSubstr("the HNSW neighbours claims 549755813888 values of 4 bytes"));
}

TEST(FaissIndexCheck, KindsTheCheckDoesNotCoverAreRefusedBeforeFaissReadsThem) {
  const Tensor references = testing::RandomMatrix(64, 8, 11);
  const PlaceIndex index = Build(references, "IVF2,Flat");
  std::vector<uint8_t> bytes = index.Serialize();
  std::memcpy(bytes.data(), "IxHe", 4);  // LSH
  EXPECT_THAT(DeserializeError(bytes, index),
              HasSubstr("db.vprdb: its FAISS index is of kind \"IxHe\", which vprfilter does not "
                        "read"));
  bytes = index.Serialize();
  std::memcpy(bytes.data() + FindFourCC(bytes, "ilar"), "ilod", 4);  // lists in another file
  EXPECT_THAT(DeserializeError(bytes, index), HasSubstr("inverted lists \"ilod\""));
}

TEST(FaissIndexCheck, KindsTheCheckDoesNotCoverAreRefusedWhenBuilding) {
  const Tensor references = testing::RandomMatrix(300, 8, 8);
  for (const std::string factory : {"LSH", "IVF4,PQ4x4fs", "IDMap,Flat"}) {
    SCOPED_TRACE(factory);
    try {
      Build(references, factory);
      ADD_FAILURE() << "built";
    } catch (const Error& e) {
      EXPECT_THAT(e.what(), HasSubstr("PlaceIndexOptions::factory \"" + factory + "\""));
      EXPECT_THAT(e.what(), HasSubstr("a kind vprfilter does not check when reading"));
    }
  }
}

}  // namespace
}  // namespace vprfilter
