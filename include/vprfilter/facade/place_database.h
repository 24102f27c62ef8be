#pragma once

// PlaceDatabase: the reference descriptors of a map, one name per reference, and the identity
// (model, preprocessing, layer, filter) they were computed with. Exact search by blocked
// matrix products (cosine distance; SAD for seqslam-pixels descriptors, TopMatchOptions::distance);
// the results are exactly those of `vprfilter match` (method.md §6), ties included. For large maps
// an optional approximate FAISS index (BuildIndex, docs/index.md) chooses the candidates instead.
// Saved to a versioned, checksummed file (docs/formats.md, "Place database"), index included.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/tensor.h"
#include "vprfilter/facade/describer.h"
#include "vprfilter/matching/place_index.h"
#include "vprfilter/matching/top_matches.h"

namespace vprfilter {

struct PlaceSearchOptions {
  // Nearest references returned per query (fewer when the database is smaller).
  int64_t k = 5;
  // Quality exclusion window in reference frames (method.md §6); the authors' value.
  int64_t window = kAuthorsQualityWindow;
  // References per matrix-product block (memory: queries x block_size floats).
  int64_t block_size = kDefaultReferenceBlock;
  // cosine (CNN descriptors) or sad (seqslam-pixels descriptors).
  DistanceKind distance = DistanceKind::kCosine;
  // With an index (PlaceDatabase::BuildIndex): its search parameters (nprobe, ef_search).
  IndexSearchOptions index;

  // Error naming the field for k < 1, window < 0, block_size < 1 or bad index options.
  void Check() const;
};

// Row-major results of a search of `num_queries` queries.
struct PlaceSearchResult {
  int64_t num_queries = 0;
  int64_t k = 0;                 // min(PlaceSearchOptions::k, database size)
  std::vector<float> distances;  // num_queries x k distances, nearest first
  std::vector<int64_t> indices;  // num_queries x k reference indices (ties: lower index first)
  std::vector<double> quality;   // num_queries: the paper's quality of the best match
  int64_t zero_norm_count = 0;   // zero-norm query or reference descriptors met
};

class PlaceDatabase {
 public:
  // An empty database of `dim`-long descriptors. The identity's dim, when set, must equal `dim`.
  // Without a describer record (describer() null) it cannot be reopened alone as a Localizer
  // (Localizer::Open); without an identity (identity().empty()) its descriptors cannot be
  // checked against a Describer's, so a Localizer refuses it.
  explicit PlaceDatabase(int64_t dim, DescriptorIdentity identity = {});
  // An empty database for `describer`'s descriptors: its dim, identity and describer record.
  explicit PlaceDatabase(const Describer& describer);
  PlaceDatabase() = default;

  // Appends `count` row-major descriptors (count x dim floats) with one name each; empty `names`
  // names them by their index ("0", "1", ...). With an index they are added to it too, without
  // retraining (it stays trained on the references it was built from: rebuild it with BuildIndex
  // once the map has grown much). Error for a wrong name count or non-finite values.
  void Add(const float* descriptors, int64_t count, const std::vector<std::string>& names = {});
  void Add(const Tensor& descriptors, const std::vector<std::string>& names = {});

  int64_t size() const { return static_cast<int64_t>(names_.size()); }
  int64_t dim() const { return dim_; }
  const std::vector<std::string>& names() const { return names_; }
  const DescriptorIdentity& identity() const { return identity_; }
  // How to open the describer of these descriptors again (Describer::ToJson: model files,
  // resolved preprocessing, layer, filter); null when the database was made from descriptors
  // without one. Saved with the database, so that Localizer::Open needs only the file.
  const nlohmann::json& describer() const { return describer_; }
  // Records `describer` as the maker of these descriptors: its identity and its record. Error when
  // its dim differs, or when the database already has an identity (rows added) that differs from
  // the describer's, naming the differing field.
  void SetDescriber(const Describer& describer);
  // The same from a record and identity saved elsewhere (a descriptor store's provenance); Error
  // naming `where` when the record does not read as a Describer's options or the identity's dim
  // differs.
  void SetDescriber(const nlohmann::json& record, const DescriptorIdentity& identity,
                    const std::string& where);
  // size() x dim() descriptors, row-major. For a loaded database they are the file's, memory-
  // mapped (read on use, not copied; valid while this database or a copy of it lives).
  const float* descriptors() const { return mapped_ != nullptr ? mapped_ : descriptors_.data(); }
  // Free-form provenance saved with the database (image folder, ...).
  nlohmann::json& metadata() { return metadata_; }
  const nlohmann::json& metadata() const { return metadata_; }

  // Builds an approximate index over the references (PlaceIndex::Build; errors name the
  // PlaceIndexOptions field); Search and Match without keep_distances then use it
  // (IndexedTopMatches: the candidates are approximate, their distances exact). Replaces any index.
  void BuildIndex(const PlaceIndexOptions& options);
  // Uses an index built elsewhere over these references (e.g. by another process, sent as
  // PlaceIndex::Serialize bytes). Error unless it holds size() references of length dim().
  void AttachIndex(std::shared_ptr<const PlaceIndex> index);
  void DropIndex() { index_.reset(); }
  // The index, or null for exact search.
  const PlaceIndex* index() const { return index_.get(); }

  // The k nearest references of each of `num_queries` row-major queries (num_queries x dim).
  // Thread-safe (read-only). Error for an empty database or bad options.
  PlaceSearchResult Search(const float* queries, int64_t num_queries,
                           const PlaceSearchOptions& options = {}) const;
  // The full per-query matches (best, quality, top list, optionally the whole distance matrix),
  // exactly what `vprfilter match` computes; with an index and without keep_distances, through the
  // index with `search`'s parameters (keep_distances always searches exactly).
  TopMatchResult Match(const Tensor& queries, const TopMatchOptions& options,
                       const IndexSearchOptions& search = {}) const;

  // The full num_queries x size() distance matrix of row-major queries (num_queries x dim),
  // exact (never through the index), with `distance`: what `vprfilter match` writes as
  // distances.npy, and what evaluation takes. Memory: num_queries x size() floats.
  Tensor Distances(const float* queries, int64_t num_queries,
                   DistanceKind distance = DistanceKind::kCosine) const;

  // Error unless `describer` (a Describer's identity) equals this database's identity, naming the
  // differing field (a database without an identity says that it records none); `what` names the
  // database in the message (e.g. its file).
  void CheckCompatible(const DescriptorIdentity& describer, const std::string& what) const;

  // Writes the file atomically (temporary name, then rename). Error naming the file.
  void Save(const std::string& path) const;
  // Reads and verifies a file (magic, version, sizes before allocating, SHA-256 checksum). Error
  // naming the file and what is wrong (truncated, tampered, unsupported version, ...). The
  // descriptors stay in the file, memory-mapped (descriptors()): a map larger than memory loads,
  // and only the rows a search reads are paged in. Replace the file by renaming (as Save does),
  // not by overwriting it in place, while a database loaded from it is in use.
  static PlaceDatabase Load(const std::string& path);

 private:
  ReferenceRows Rows() const;

  int64_t dim_ = 0;
  DescriptorIdentity identity_;
  nlohmann::json describer_;  // null: none recorded
  // The rows: owned (descriptors_, what Add appends to) or, for a loaded database, the mapped
  // file's (mapped_, kept alive by mapping_; shared by copies, never written).
  Tensor descriptors_;
  std::shared_ptr<const void> mapping_;
  const float* mapped_ = nullptr;
  ReferenceNorms norms_;  // kept up to date by Add: a search must not recompute them
  std::vector<std::string> names_;
  nlohmann::json metadata_ = nlohmann::json::object();
  // Never changed once made (Add replaces it by a grown copy), so copies of a database share it.
  std::shared_ptr<const PlaceIndex> index_;
};

}  // namespace vprfilter
