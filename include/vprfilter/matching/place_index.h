#pragma once

// Approximate nearest-reference search for large maps (docs/index.md): a FAISS index built from a
// factory string ("IVF4096,PQ32", "HNSW32", "OPQ64,IVF1024,PQ64"), trained on a sample of the
// references, optionally after a PCA to fewer dimensions. Exact search stays BlockedTopMatches;
// this only chooses candidates, which IndexedTopMatches re-ranks by their exact distances.
// FAISS is an internal detail: nothing of it appears in this header.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/tensor.h"
#include "vprfilter/matching/top_matches.h"

namespace vprfilter {

struct PlaceIndexOptions {
  // FAISS index factory string (faiss::index_factory), e.g. "IVF4096,PQ32" or "HNSW32". Empty:
  // no index, exact search. "Flat" is refused: it is the exact search, done by BlockedTopMatches.
  std::string factory;
  // References the index is trained on: a random sample of this many (all when the database is
  // smaller). FAISS asks for >= 39 per IVF list (IVF4096: 159,744) and >= 9,984 for PQ codes.
  int64_t train_size = 100000;
  // > 0: a FAISS PCAMatrix to this many dimensions before the index (trained on the same sample).
  int64_t pca_dim = 0;
  // Seed of the training sample.
  uint32_t seed = 1;

  // Error naming the field for train_size < 1 or pca_dim < 0.
  void Check() const;
};

struct IndexSearchOptions {
  // IVF indexes: inverted lists visited per query (FAISS nprobe).
  int64_t nprobe = 32;
  // HNSW indexes: candidate list length of the graph search (FAISS efSearch).
  int64_t ef_search = 128;
  // IVF indexes: inverted lists, those with the centroids farthest from the query first, whose
  // members are the candidates for the farthest reference (the quality's largest distance; their
  // distances are computed exactly). Every list: that distance is exact.
  int64_t far_lists = 1;

  // Error naming the field for nprobe, ef_search or far_lists < 1.
  void Check() const;
};

// A trained FAISS index over L2-normalised references (cosine distance = squared L2 distance / 2,
// the same order as inner product; L2 because FAISS's PCA centres the data, which keeps L2
// distances and changes inner products). Searching is thread-safe (read-only).
class PlaceIndex {
 public:
  // Samples options.train_size references, trains, and adds every reference. Error naming
  // PlaceIndexOptions::factory and the string for a string FAISS rejects, for "Flat", and for a
  // pca_dim not below the descriptor length.
  static PlaceIndex Build(const ReferenceRows& references, const PlaceIndexOptions& options);
  static PlaceIndex Build(const Tensor& references, const PlaceIndexOptions& options);
  // Reads what Serialize wrote; error naming `what` (e.g. the database file) when FAISS cannot.
  static PlaceIndex Deserialize(std::vector<uint8_t> bytes, const nlohmann::json& info,
                                const std::string& what);

  PlaceIndex();
  ~PlaceIndex();
  PlaceIndex(PlaceIndex&&) noexcept;
  PlaceIndex& operator=(PlaceIndex&&) noexcept;

  // Adds `count` more references (count x dim, row-major) after the ones it holds.
  void Add(const float* references, int64_t count);

  // For each of `num_queries` queries (num_queries x dim): the `k` nearest candidates by the
  // index's own (approximate) distances, -1 where it found fewer, and candidates for the farthest
  // reference (for the quality's largest distance; docs/index.md, "Candidates and quality"). IVF
  // indexes: the members of the options.far_lists non-empty inverted lists whose centroids are
  // farthest from the query; others: the nearest reference to the negated query (on unit vectors
  // |x + q| is smallest where the cosine distance to q is largest).
  struct Candidates {
    std::vector<int64_t> nearest;  // num_queries x k
    // Query q's farthest candidates: far[far_begin[q]] .. far[far_begin[q + 1] - 1].
    std::vector<int64_t> far_begin;  // num_queries + 1
    std::vector<int64_t> far;
  };
  Candidates Search(const float* queries, int64_t num_queries, int64_t k,
                    const IndexSearchOptions& options) const;

  // FAISS's own serialisation (faiss::write_index to memory).
  std::vector<uint8_t> Serialize() const;
  // factory, pca_dim, train_size (the size used), seed, num_references, dim.
  const nlohmann::json& info() const { return info_; }
  int64_t size() const;
  // Length of the descriptors it indexes (before any PCA); 0 when default-made.
  int64_t dim() const;
  // Its memory: the bytes of the serialised index (codes, lists, graph, transforms), plus what is
  // rebuilt on loading (IVF-PQ's precomputed distance tables, the centroid rows of the far search).
  int64_t MemoryBytes() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  nlohmann::json info_;
};

// The top matches (TopMatchResult, as BlockedTopMatches) with `index` choosing the candidates:
// each query asks the index for k' = max(k, 2 * window + 2) candidates, re-ranks them by
// their exact distances to `references` (ties: lower index first) and keeps the k nearest; the
// quality uses the smallest candidate distance as the minimum, the largest exact distance of the
// candidates and the farthest candidates (Candidates::far) as the maximum, and the first re-ranked
// candidate outside the window. Cosine only; keep_distances is refused (use BlockedTopMatches).
TopMatchResult IndexedTopMatches(const PlaceIndex& index, const Tensor& queries,
                                 const ReferenceRows& references, const ReferenceNorms& norms,
                                 const TopMatchOptions& options, const IndexSearchOptions& search);
TopMatchResult IndexedTopMatches(const PlaceIndex& index, const Tensor& queries,
                                 const Tensor& references, const ReferenceNorms& norms,
                                 const TopMatchOptions& options, const IndexSearchOptions& search);

}  // namespace vprfilter
