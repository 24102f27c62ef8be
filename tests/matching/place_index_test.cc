// PlaceIndex and IndexedTopMatches: an index that visits everything gives exactly the exact
// search's matches (ties included), approximate indexes reach a stated recall@1 on a clustered
// set, and bad factory strings or options are errors naming the field and the string.

#include "vprfilter/matching/place_index.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/evaluation/place_matching.h"
#include "vprfilter/matching/cosine_distance.h"
#include "vprfilter/matching/top_matches.h"

namespace vprfilter {
namespace {

// The clustered recipe of bench/index_bench: `centres` Gaussian centres of norm ~1, each row a
// random centre plus Gaussian noise of norm ~`spread`.
Tensor Clustered(int64_t n, int64_t d, int64_t centres, double spread, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> c(centres * d);
  for (float& v : c) v = g(rng) / std::sqrt(static_cast<float>(d));
  std::uniform_int_distribution<int64_t> pick(0, centres - 1);
  Tensor t({n, d});
  const float noise = static_cast<float>(spread / std::sqrt(static_cast<double>(d)));
  for (int64_t i = 0; i < n; ++i) {
    const float* centre = c.data() + pick(rng) * d;
    for (int64_t j = 0; j < d; ++j) t.data()[i * d + j] = centre[j] + noise * g(rng);
  }
  return t;
}

// Queries near references: a reference plus noise of norm ~`spread`.
Tensor NearQueries(const Tensor& references, int64_t nq, double spread, uint64_t seed) {
  const int64_t d = references.dim(1);
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::uniform_int_distribution<int64_t> pick(0, references.dim(0) - 1);
  Tensor q({nq, d});
  const float noise = static_cast<float>(spread / std::sqrt(static_cast<double>(d)));
  for (int64_t i = 0; i < nq; ++i) {
    const float* r = references.data() + pick(rng) * d;
    for (int64_t j = 0; j < d; ++j) q.data()[i * d + j] = r[j] + noise * g(rng);
  }
  return q;
}

double RecallAt1(const TopMatchResult& approximate, const TopMatchResult& exact) {
  int64_t hits = 0;
  for (size_t q = 0; q < exact.matches.size(); ++q) {
    hits += approximate.matches[q].best == exact.matches[q].best;
  }
  return static_cast<double>(hits) / static_cast<double>(exact.matches.size());
}

TEST(PlaceIndexTest, ExhaustiveIndexGivesTheExactMatchesTiesIncluded) {
  const int64_t n = 1500, d = 48, nq = 60;
  Tensor references = testing::RandomMatrix(n, d, 3);
  // Exact duplicates (also far apart): ties that must go to the lower index.
  for (int64_t i = 9; i < n; i += 11)
    std::copy_n(references.data() + (i - 4) * d, d, references.data() + i * d);
  for (int64_t i = 0; i < 40; ++i)
    std::copy_n(references.data() + i * d, d, references.data() + (n - 1 - i) * d);
  Tensor queries = testing::RandomMatrix(nq, d, 4);
  for (int64_t q = 0; q < nq; q += 4) {
    std::copy_n(references.data() + (q + 5) * d, d, queries.data() + q * d);
  }
  const ReferenceNorms norms = ComputeReferenceNorms(references);
  TopMatchOptions options;
  options.k = 20;
  options.window = 3;
  const TopMatchResult exact = BlockedTopMatches(queries, references, norms, options);
  // IVF with every list probed compares every reference: the candidates are the exact ones.
  PlaceIndexOptions build;
  build.factory = "IVF8,Flat";
  const PlaceIndex index = PlaceIndex::Build(references, build);
  IndexSearchOptions search;
  search.nprobe = 8;
  search.far_lists = 8;
  const TopMatchResult found =
      IndexedTopMatches(index, queries, references, norms, options, search);
  ASSERT_EQ(found.matches.size(), exact.matches.size());
  for (int64_t q = 0; q < nq; ++q) {
    const QueryMatch& a = found.matches[q];
    const QueryMatch& e = exact.matches[q];
    EXPECT_EQ(a.top, e.top) << "query " << q;
    EXPECT_EQ(a.best, e.best) << "query " << q;
    ASSERT_EQ(a.top_distances.size(), e.top_distances.size());
    for (size_t i = 0; i < a.top_distances.size(); ++i) {
      EXPECT_NEAR(a.top_distances[i], e.top_distances[i], 1e-5) << "query " << q;
    }
    EXPECT_NEAR(a.quality, e.quality, 1e-3 * std::max(1.0, std::abs(e.quality))) << "query " << q;
  }
}

TEST(PlaceIndexTest, ApproximateIndexesReachTheirRecallOnAClusteredSet) {
  // 20,000 x 64 references in 100 clusters (noise 0.6), queries near references (noise 0.2),
  // nprobe 16, ef_search 128 (the default). Measured recall@1: HNSW32 0.973, IVF64,PQ16 1.000,
  // PCA 32 + IVF64,Flat 1.000; the thresholds leave a margin below that.
  const int64_t n = 20000, d = 64, nq = 300;
  const Tensor references = Clustered(n, d, 100, 0.6, 5);
  const Tensor queries = NearQueries(references, nq, 0.2, 6);
  const ReferenceNorms norms = ComputeReferenceNorms(references);
  TopMatchOptions options;
  options.k = 10;
  options.window = 2;
  const TopMatchResult exact = BlockedTopMatches(queries, references, norms, options);
  struct Case {
    std::string factory;
    int64_t pca_dim;
    double min_recall;
  };
  for (const Case& c :
       {Case{"HNSW32", 0, 0.93}, Case{"IVF64,PQ16", 0, 0.90}, Case{"IVF64,Flat", 32, 0.90}}) {
    PlaceIndexOptions build;
    build.factory = c.factory;
    build.pca_dim = c.pca_dim;
    build.train_size = 10000;
    const PlaceIndex index = PlaceIndex::Build(references, build);
    EXPECT_EQ(index.info().at("train_size"), 10000);
    EXPECT_EQ(index.size(), n);
    IndexSearchOptions search;
    search.nprobe = 16;
    const TopMatchResult found =
        IndexedTopMatches(index, queries, references, norms, options, search);
    const double recall = RecallAt1(found, exact);
    EXPECT_GE(recall, c.min_recall) << c.factory << " pca " << c.pca_dim;
    std::printf("%s pca %lld: recall@1 %.3f, %lld index bytes\n", c.factory.c_str(),
                static_cast<long long>(c.pca_dim), recall,
                static_cast<long long>(index.MemoryBytes()));
  }
}

// References along a smooth closed curve: each frame's nearest neighbours are the frames next to
// it, so the quality's "nearest reference outside the window of the best" is a frame just beyond
// the window, found only if the search keeps more than the 2 * window + 1 candidates inside it
// even when k asks for fewer. Compared with the full-matrix matching (CosineDistances and
// MatchPlaces), code separate from the CandidateQuality that the blocked and indexed searches
// share (comparing those two with each other would not see a fault there).
TEST(PlaceIndexTest, QualityWithFewerTopMatchesThanTheWindowEqualsFullMatrixMatching) {
  const int64_t n = 200, d = 16;
  Tensor references({n, d});
  for (int64_t i = 0; i < n; ++i) {
    const double t = 2 * M_PI * static_cast<double>(i) / n;
    for (int64_t k = 1; k <= d / 2; ++k) {
      references.data()[i * d + 2 * k - 2] = static_cast<float>(std::cos(k * t) / k);
      references.data()[i * d + 2 * k - 1] = static_cast<float>(std::sin(k * t) / k);
    }
  }
  const int64_t picked[] = {3, 57, 100, 198};
  Tensor queries({4, d});
  for (int64_t q = 0; q < 4; ++q) {
    std::copy_n(references.data() + picked[q] * d, d, queries.data() + q * d);
  }
  const ReferenceNorms norms = ComputeReferenceNorms(references);
  PlaceIndexOptions build;
  build.factory = "IVF1,Flat";  // one list: the candidates are the exact nearest ones
  build.train_size = n;
  const PlaceIndex index = PlaceIndex::Build(references, build);
  IndexSearchOptions search;
  search.nprobe = 1;
  const Tensor distances = CosineDistances(queries, references);
  for (const int64_t window : {1, 2, 5}) {
    for (const int64_t k : {int64_t{1}, int64_t{2}, 2 * window + 1}) {
      const std::vector<QueryMatch> exact = MatchPlaces(distances, window, k);
      TopMatchOptions options;
      options.k = k;
      options.window = window;
      const TopMatchResult found =
          IndexedTopMatches(index, queries, references, norms, options, search);
      ASSERT_EQ(found.matches.size(), exact.size());
      for (size_t q = 0; q < exact.size(); ++q) {
        const std::string where = "query " + std::to_string(q) + ", window " +
                                  std::to_string(window) + ", k " + std::to_string(k);
        EXPECT_EQ(found.matches[q].best, picked[q]) << where;
        ASSERT_GT(exact[q].quality, 0.01) << where;  // a nonzero quality to compare
        EXPECT_NEAR(found.matches[q].quality, exact[q].quality, 1e-3 * exact[q].quality) << where;
      }
    }
  }
}

TEST(PlaceIndexTest, SerialisedIndexSearchesTheSame) {
  const Tensor references = Clustered(3000, 32, 30, 0.5, 7);
  const Tensor queries = NearQueries(references, 50, 0.2, 8);
  PlaceIndexOptions build;
  build.factory = "IVF16,PQ8";
  const PlaceIndex index = PlaceIndex::Build(references, build);
  const PlaceIndex copy = PlaceIndex::Deserialize(index.Serialize(), index.info(), "test");
  IndexSearchOptions search;
  const PlaceIndex::Candidates a = index.Search(queries.data(), 50, 12, search);
  const PlaceIndex::Candidates b = copy.Search(queries.data(), 50, 12, search);
  EXPECT_EQ(a.nearest, b.nearest);
  EXPECT_EQ(a.far_begin, b.far_begin);
  EXPECT_EQ(a.far, b.far);
  std::vector<uint8_t> broken = index.Serialize();
  broken.resize(broken.size() / 2);
  EXPECT_THROW(PlaceIndex::Deserialize(broken, index.info(), "test"), Error);
}

TEST(PlaceIndexTest, ErrorsNameTheFieldAndTheString) {
  const Tensor references = testing::RandomMatrix(500, 16, 9);
  PlaceIndexOptions build;
  build.factory = "IVF16,Bogus7";
  try {
    PlaceIndex::Build(references, build);
    FAIL() << "a bad factory string was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("PlaceIndexOptions::factory \"IVF16,Bogus7\""),
              std::string::npos)
        << e.what();
  }
  build.factory = "Flat";
  EXPECT_THROW(PlaceIndex::Build(references, build), Error);
  build.factory = "HNSW8";
  build.pca_dim = 16;
  try {
    PlaceIndex::Build(references, build);
    FAIL() << "a PCA to the full dimension was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("PlaceIndexOptions::pca_dim"), std::string::npos);
  }
  build.pca_dim = 0;
  build.train_size = 0;
  EXPECT_THROW(PlaceIndex::Build(references, build), Error);
  IndexSearchOptions search;
  search.nprobe = 0;
  try {
    search.Check();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("IndexSearchOptions::nprobe"), std::string::npos);
  }
  // SAD and full matrices are exact-only.
  build.train_size = 100;
  const PlaceIndex index = PlaceIndex::Build(references, build);
  const ReferenceNorms norms = ComputeReferenceNorms(references);
  TopMatchOptions options;
  options.keep_distances = true;
  EXPECT_THROW(IndexedTopMatches(index, references, references, norms, options, {}), Error);
  options.keep_distances = false;
  options.distance = DistanceKind::kSad;
  EXPECT_THROW(IndexedTopMatches(index, references, references, norms, options, {}), Error);
}

}  // namespace
}  // namespace vprfilter
