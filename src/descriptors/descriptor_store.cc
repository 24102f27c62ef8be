// Reading a descriptor store: the manifest checked, its shards memory-mapped read-only
// (descriptors/descriptor_store.h, docs/formats.md "Descriptor store").

#include "vprfilter/descriptors/descriptor_store.h"

#include <algorithm>
#include <filesystem>

#include <fmt/format.h>

#include "core/mapped_file.h"
#include "descriptor_store_internal.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/model/model_identity.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

using internal::MappedFile;

// Checks one shard's .npy against its manifest entry and maps it.
std::unique_ptr<MappedFile> MapShard(const std::string& npy, int64_t rows, int64_t dim,
                                     uint64_t bytes, const std::string& manifest,
                                     DescriptorShard& shard) {
  if (!fs::exists(npy)) {
    throw Error(fmt::format("{}: shard file {} is missing", manifest, npy));
  }
  const NpyHeader h = ReadNpyHeader(npy);
  if (h.descr != "<f4" || h.fortran_order) {
    throw Error(fmt::format("{}: expected float32 ('<f4') in C order, got '{}'{}", npy, h.descr,
                            h.fortran_order ? " in Fortran order" : ""));
  }
  if (h.shape != Shape{rows, dim}) {
    throw Error(fmt::format("{}: shape {} differs from the {} x {} that {} records", npy,
                            ShapeToString(h.shape), rows, dim, manifest));
  }
  const uint64_t need = h.data_offset + static_cast<uint64_t>(rows * dim) * sizeof(float);
  if (h.file_size < need) {
    throw Error(fmt::format("{} is truncated: {} x {} float32 need {} bytes, the file has {}", npy,
                            rows, dim, need, h.file_size));
  }
  if (h.file_size != bytes) {
    throw Error(fmt::format("{} has {} bytes, {} records {}", npy, h.file_size, manifest, bytes));
  }
  if (h.data_offset % alignof(float) != 0) {
    throw Error(
        fmt::format("{}: its data starts at byte {}, not on a float boundary", npy, h.data_offset));
  }
  shard.path = npy;
  shard.rows = rows;
  if (rows == 0) return nullptr;
  auto mapped = std::make_unique<MappedFile>(npy, static_cast<size_t>(h.file_size));
  shard.data = reinterpret_cast<const float*>(mapped->bytes() + h.data_offset);
  return mapped;
}

}  // namespace

struct DescriptorStore::Impl {
  std::string path;
  int64_t rows = 0, dim = 0;
  std::vector<std::string> names;
  json source, provenance;
  std::vector<DescriptorShard> shards;
  std::vector<std::unique_ptr<MappedFile>> mappings;
};

DescriptorStore::DescriptorStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DescriptorStore::DescriptorStore(DescriptorStore&&) noexcept = default;
DescriptorStore& DescriptorStore::operator=(DescriptorStore&&) noexcept = default;
DescriptorStore::~DescriptorStore() = default;

DescriptorStore DescriptorStore::Open(const std::string& manifest,
                                      const DescriptorStoreOptions& options) {
  using internal::Require;
  if (!fs::exists(manifest)) {
    throw Error("descriptor store manifest " + manifest +
                " does not exist (it is written once all shards are present; `vprfilter "
                "merge-shards` writes it from shards gathered later)");
  }
  const json doc = ReadJsonObject(manifest, "descriptor store manifest");
  internal::CheckFormat(doc, internal::kStoreFormat, manifest);
  auto impl = std::make_unique<Impl>();
  impl->path = manifest;
  impl->rows = Require<int64_t>(doc, "rows", manifest);
  impl->dim = Require<int64_t>(doc, "dim", manifest);
  impl->names = Require<std::vector<std::string>>(doc, "names", manifest);
  impl->source = Require<json>(doc, "source", manifest);
  impl->provenance = Require<json>(doc, "provenance", manifest);
  if (impl->dim < 1 || impl->rows < 0) {
    throw Error(fmt::format("{}: bad size {} x {}", manifest, impl->rows, impl->dim));
  }
  if (static_cast<int64_t>(impl->names.size()) != impl->rows) {
    throw Error(fmt::format("{}: {} names for {} rows", manifest, impl->names.size(), impl->rows));
  }
  if (internal::NamesSha256(impl->names) != Require<std::string>(doc, "names_sha256", manifest)) {
    throw Error(manifest + ": 'names' do not match 'names_sha256'");
  }
  const json entries = Require<json>(doc, "shards", manifest);
  if (!entries.is_array() || entries.empty()) {
    throw Error(manifest + ": 'shards' must be a non-empty list");
  }
  const fs::path dir = fs::path(manifest).parent_path();
  int64_t next = 0;
  for (size_t i = 0; i < entries.size(); ++i) {
    const json& e = entries[i];
    const std::string where = fmt::format("{} (shards[{}])", manifest, i);
    DescriptorShard shard;
    shard.first = Require<int64_t>(e, "first", where);
    const int64_t rows = Require<int64_t>(e, "rows", where);
    if (shard.first != next || rows < 0) {
      throw Error(fmt::format("{}: rows {}..{} do not follow the shards before (which end at {})",
                              where, shard.first, shard.first + rows, next));
    }
    next += rows;
    const std::string npy = (dir / Require<std::string>(e, "file", where)).string();
    impl->mappings.push_back(
        MapShard(npy, rows, impl->dim, Require<uint64_t>(e, "bytes", where), manifest, shard));
    if (options.verify_checksums && Sha256OfFile(npy) != Require<std::string>(e, "sha256", where)) {
      throw Error(npy + ": SHA-256 differs from " + manifest + " (the file was changed)");
    }
    impl->shards.push_back(shard);
  }
  if (next != impl->rows) {
    throw Error(
        fmt::format("{}: the shards hold {} rows, 'rows' says {}", manifest, next, impl->rows));
  }
  return DescriptorStore(std::move(impl));
}

const std::string& DescriptorStore::path() const { return impl_->path; }
int64_t DescriptorStore::rows() const { return impl_->rows; }
int64_t DescriptorStore::dim() const { return impl_->dim; }
const std::vector<std::string>& DescriptorStore::names() const { return impl_->names; }
const nlohmann::json& DescriptorStore::source() const { return impl_->source; }
const nlohmann::json& DescriptorStore::provenance() const { return impl_->provenance; }
const std::vector<DescriptorShard>& DescriptorStore::shards() const { return impl_->shards; }

Tensor DescriptorStore::ReadRows(const std::vector<int64_t>& indices) const {
  const int64_t d = impl_->dim;
  Tensor out({static_cast<int64_t>(indices.size()), d});
  const auto& shards = impl_->shards;
  for (size_t i = 0; i < indices.size(); ++i) {
    const int64_t row = indices[i];
    if (row < 0 || row >= impl_->rows) {
      throw Error(fmt::format("DescriptorStore::ReadRows(indices): row {} outside 0..{} of {}", row,
                              impl_->rows - 1, impl_->path));
    }
    // The last shard starting at or before `row` that holds rows (empty shards are skipped).
    auto it = std::upper_bound(shards.begin(), shards.end(), row,
                               [](int64_t r, const DescriptorShard& s) { return r < s.first; });
    while ((it - 1)->rows == 0) --it;
    const DescriptorShard& s = *(it - 1);
    std::copy_n(s.data + (row - s.first) * d, d, out.data() + i * d);
  }
  return out;
}

Tensor DescriptorStore::ReadAll() const {
  Tensor out({impl_->rows, impl_->dim});
  for (const DescriptorShard& s : impl_->shards) {
    if (s.rows > 0) std::copy_n(s.data, s.rows * impl_->dim, out.data() + s.first * impl_->dim);
  }
  return out;
}

std::string SourceDifference(const DescriptorStore& a, const DescriptorStore& b) {
  const std::string d = internal::JsonDifference(a.source(), b.source(), b.path());
  return d.empty() ? "" : fmt::format("in {}, {}", a.path(), d);
}

bool IsDescriptorManifest(const std::string& path) {
  return path.size() >= 5 && path.substr(path.size() - 5) == ".json";
}

}  // namespace vprfilter
