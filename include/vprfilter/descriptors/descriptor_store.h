#pragma once

// Descriptor stores larger than memory (docs/formats.md, "Descriptor store"): the descriptors of
// one image folder written by N independent runs as N shard .npy files, each a contiguous block
// of rows (whole describe batches), plus one JSON manifest. Reading a manifest memory-maps the
// shards read-only; nothing is copied until a caller asks for rows.
//
// Files beside the manifest DIR/NAME.json: shard I of N is DIR/NAME.shard-I-of-N.npy (float32,
// C order, rows x dim) with its shard manifest DIR/NAME.shard-I-of-N.json. A run writes its two
// shard files; the manifest is written, after checking that the N shards agree, by the run that
// finds all N shard manifests present (CompleteDescriptorManifest), or later by `vprfilter
// merge-shards` when the shards were made on machines without a shared folder.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/core/tensor.h"

namespace vprfilter {

// Shard I of N (0 <= I < N).
struct ShardSpec {
  int64_t index = 0;  // I, 0-based
  int64_t count = 1;  // N

  // Error naming the field unless count >= 1 and 0 <= index < count.
  void Check() const;
};
// "I/N", e.g. "0/4"; Error naming the text otherwise.
ShardSpec ParseShardSpec(const std::string& text);

struct RowRange {
  int64_t first = 0;
  int64_t count = 0;
};
// The rows of `shard` among `total`: contiguous blocks of whole batches of `batch` rows, the
// ceil(total / batch) batches split as the ranks of an MPI run split them (BlockOfRank: in order,
// the first B mod N shards one batch more). Whole batches keep every forward pass the same as in an
// unsharded describe, so the concatenated shards are bitwise its output. A shard may be empty
// when there are fewer batches than shards.
RowRange ShardRows(int64_t total, int64_t batch, const ShardSpec& shard);

// DIR/NAME.shard-I-of-N.npy and .json for the manifest DIR/NAME.json. Error unless `manifest`
// ends in .json.
std::string ShardNpyPath(const std::string& manifest, const ShardSpec& shard);
std::string ShardManifestPath(const std::string& manifest, const ShardSpec& shard);

// What a store's shards share.
struct DescriptorStoreInfo {
  std::vector<std::string> names;  // every row's name (image file name), in folder order
  int64_t dim = 0;                 // descriptor length
  int64_t batch_size = 1;          // rows per batch, the unit of ShardRows
  // How the descriptors were made (describe: descriptor kind and DescriptorIdentity, or the
  // pixel options): shards whose sources differ are never combined.
  nlohmann::json source = nlohmann::json::object();
  // Where they came from (describer options with file paths, image folder): machine-dependent,
  // not compared; the manifest keeps shard 0's.
  nlohmann::json provenance = nlohmann::json::object();
};

// Writes shard `shard` of the store `manifest`: `descriptors` are its ShardRows of info.names
// (count x info.dim). Writes ShardNpyPath, then ShardManifestPath, each atomically, so that a
// present shard manifest always has its complete .npy. Error naming the file or field.
void WriteDescriptorShard(const std::string& manifest, const ShardSpec& shard,
                          const DescriptorStoreInfo& info, const Tensor& descriptors);

// Writes `manifest` from the shard manifests of all `num_shards` shards once all are present,
// after checking that they agree: the same source, dim, batch size, row count, N and names, and
// rows that tile 0..rows-1 in order (no gap, no overlap), each .npy of its recorded size. Returns
// the indices of the missing shard manifests (nothing written) or an empty list (written,
// atomically). Error naming the file at fault.
std::vector<int64_t> CompleteDescriptorManifest(const std::string& manifest, int64_t num_shards);

struct DescriptorStoreOptions {
  // Also compare each shard's SHA-256 with the manifest (reads every byte once). Sizes, headers
  // (float32, C order, shape) and row counts are always checked.
  bool verify_checksums = false;
};

struct DescriptorShard {
  std::string path;   // the shard's .npy
  int64_t first = 0;  // index of its first row in the store
  int64_t rows = 0;
  const float* data = nullptr;  // rows x dim floats, mapped read-only (nullptr when rows == 0)
};

// An opened manifest: its shards memory-mapped read-only (the mapping lives as long as the store).
class DescriptorStore {
 public:
  // Reads the manifest and maps every shard, checking the manifest (format, version, shards tiling
  // the rows, names) and each .npy (size, '<f4', C order, shape rows x dim). Error naming the file.
  static DescriptorStore Open(const std::string& manifest,
                              const DescriptorStoreOptions& options = {});

  DescriptorStore(DescriptorStore&&) noexcept;
  DescriptorStore& operator=(DescriptorStore&&) noexcept;
  ~DescriptorStore();

  const std::string& path() const;  // the manifest
  int64_t rows() const;
  int64_t dim() const;
  const std::vector<std::string>& names() const;
  const nlohmann::json& source() const;
  const nlohmann::json& provenance() const;
  const std::vector<DescriptorShard>& shards() const;

  // Copies of rows `indices` (in that order) / of every row, as an N x dim tensor.
  Tensor ReadRows(const std::vector<int64_t>& indices) const;
  Tensor ReadAll() const;

 private:
  struct Impl;
  explicit DescriptorStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// "" when two stores hold descriptors made the same way (equal sources), else a sentence naming
// the first differing field of their sources and both values.
std::string SourceDifference(const DescriptorStore& a, const DescriptorStore& b);

// True for a path ending in .json: what the commands taking descriptor files read as a manifest
// (anything else is a .npy).
bool IsDescriptorManifest(const std::string& path);

}  // namespace vprfilter
