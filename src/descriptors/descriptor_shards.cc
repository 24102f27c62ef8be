// Writing a descriptor store: one shard per run, and the manifest once all shards are present
// (descriptors/descriptor_store.h, docs/formats.md "Descriptor store").

#include <openssl/evp.h>

#include <filesystem>
#include <memory>

#include <fmt/format.h>

#include "descriptor_store_internal.h"
#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/descriptors/descriptor_store.h"
#include "vprfilter/model/model_identity.h"
#include "vprfilter/parallel/distribute.h"

namespace vprfilter {
namespace internal {

std::string NamesSha256(const std::vector<std::string>& names) {
  std::unique_ptr<EVP_MD_CTX, decltype(&EVP_MD_CTX_free)> context(EVP_MD_CTX_new(),
                                                                  &EVP_MD_CTX_free);
  if (!context || EVP_DigestInit_ex(context.get(), EVP_sha256(), nullptr) != 1) {
    throw Error("OpenSSL could not start a SHA-256 digest");
  }
  for (size_t i = 0; i < names.size(); ++i) {
    const std::string item = (i ? "\n" : "") + names[i];
    if (EVP_DigestUpdate(context.get(), item.data(), item.size()) != 1) {
      throw Error("OpenSSL SHA-256 update failed");
    }
  }
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_DigestFinal_ex(context.get(), digest, &length) != 1) {
    throw Error("OpenSSL SHA-256 final failed");
  }
  std::string hex;
  for (unsigned int i = 0; i < length; ++i) hex += fmt::format("{:02x}", digest[i]);
  return hex;
}

std::string JsonDifference(const nlohmann::json& here, const nlohmann::json& other,
                           const std::string& other_name, const std::string& path) {
  if (here == other) return "";
  if (here.is_object() && other.is_object()) {
    for (const auto& [key, value] : here.items()) {
      const std::string sub = path.empty() ? key : path + "." + key;
      if (!other.contains(key)) return fmt::format("'{}' is missing in {}", sub, other_name);
      const std::string d = JsonDifference(value, other.at(key), other_name, sub);
      if (!d.empty()) return d;
    }
    for (const auto& [key, value] : other.items()) {
      if (!here.contains(key)) {
        return fmt::format("'{}' is only in {}", path.empty() ? key : path + "." + key, other_name);
      }
    }
  }
  return fmt::format("'{}' is {} here, {} in {}", path, here.dump(), other.dump(), other_name);
}

void CheckFormat(const nlohmann::json& doc, const std::string& format, const std::string& file) {
  const std::string got = doc.value("format", "");
  if (got != format) {
    throw Error(fmt::format("{}: 'format' is '{}', expected '{}'", file, got, format));
  }
  const int version = Require<int>(doc, "version", file);
  if (version != kStoreVersion) {
    throw Error(fmt::format("{}: unsupported version {} (this build reads version {})", file,
                            version, kStoreVersion));
  }
}

}  // namespace internal

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string FileName(const std::string& path) { return fs::path(path).filename().string(); }

// A shard manifest read and checked on its own (the cross-shard checks come after).
struct ShardRecord {
  std::string file;  // the shard manifest
  json doc;
  json entry;  // doc["shard"]
  std::vector<std::string> names;
};

ShardRecord ReadShardManifest(const std::string& file, const ShardSpec& spec) {
  using internal::Require;
  ShardRecord r;
  r.file = file;
  r.doc = ReadJsonObject(file, "shard manifest");
  internal::CheckFormat(r.doc, internal::kShardFormat, file);
  if (Require<int64_t>(r.doc, "num_shards", file) != spec.count) {
    throw Error(fmt::format("{}: 'num_shards' is {}, but the file name says {}", file,
                            r.doc["num_shards"].dump(), spec.count));
  }
  r.entry = Require<json>(r.doc, "shard", file);
  if (Require<int64_t>(r.entry, "index", file) != spec.index) {
    throw Error(fmt::format("{}: 'shard.index' is {}, but the file name says {}", file,
                            r.entry["index"].dump(), spec.index));
  }
  r.names = Require<std::vector<std::string>>(r.doc, "names", file);
  if (Require<int64_t>(r.entry, "rows", file) != static_cast<int64_t>(r.names.size())) {
    throw Error(
        fmt::format("{}: {} rows but {} names", file, r.entry["rows"].dump(), r.names.size()));
  }
  return r;
}

}  // namespace

void ShardSpec::Check() const {
  if (count < 1) throw Error("ShardSpec::count must be >= 1, got " + std::to_string(count));
  if (index < 0 || index >= count) {
    throw Error(fmt::format("ShardSpec::index must be in 0..{}, got {}", count - 1, index));
  }
}

ShardSpec ParseShardSpec(const std::string& text) {
  ShardSpec spec;
  const size_t slash = text.find('/');
  try {
    size_t used_index = 0, used_count = 0;
    if (slash == std::string::npos) throw std::invalid_argument("no slash");
    spec.index = std::stoll(text.substr(0, slash), &used_index);
    spec.count = std::stoll(text.substr(slash + 1), &used_count);
    if (used_index != slash || used_count != text.size() - slash - 1) {
      throw std::invalid_argument("trailing text");
    }
  } catch (const std::exception&) {
    throw Error("shard '" + text + "': expected I/N, e.g. 0/4 (shard I of N, 0-based)");
  }
  try {
    spec.Check();
  } catch (const Error& e) {
    throw Error("shard '" + text + "': " + e.what());
  }
  return spec;
}

RowRange ShardRows(int64_t total, int64_t batch, const ShardSpec& shard) {
  shard.Check();
  if (total < 0) throw Error("ShardRows(total) must be >= 0, got " + std::to_string(total));
  if (batch < 1) throw Error("ShardRows(batch) must be >= 1, got " + std::to_string(batch));
  const ItemBlock block = BlockOfRank(static_cast<size_t>(total), static_cast<size_t>(batch),
                                      static_cast<int>(shard.index), static_cast<int>(shard.count));
  return {static_cast<int64_t>(block.begin), static_cast<int64_t>(block.size())};
}

namespace {
std::string ShardStem(const std::string& manifest, const ShardSpec& shard) {
  if (manifest.size() < 6 || manifest.substr(manifest.size() - 5) != ".json") {
    throw Error("descriptor store manifest " + manifest + ": expected a .json file name");
  }
  return fmt::format("{}.shard-{}-of-{}", manifest.substr(0, manifest.size() - 5), shard.index,
                     shard.count);
}
}  // namespace

std::string ShardNpyPath(const std::string& manifest, const ShardSpec& shard) {
  return ShardStem(manifest, shard) + ".npy";
}
std::string ShardManifestPath(const std::string& manifest, const ShardSpec& shard) {
  return ShardStem(manifest, shard) + ".json";
}

void WriteDescriptorShard(const std::string& manifest, const ShardSpec& shard,
                          const DescriptorStoreInfo& info, const Tensor& descriptors) {
  shard.Check();
  if (info.dim < 1) throw Error("DescriptorStoreInfo::dim must be >= 1");
  const RowRange range = ShardRows(static_cast<int64_t>(info.names.size()), info.batch_size, shard);
  if (descriptors.rank() != 2 || descriptors.dim(0) != range.count ||
      descriptors.dim(1) != info.dim) {
    throw Error(fmt::format(
        "WriteDescriptorShard(descriptors): shard {} of {} holds {} x {} "
        "descriptors, got {}",
        shard.index, shard.count, range.count, info.dim, ShapeToString(descriptors.shape())));
  }
  const std::string npy = ShardNpyPath(manifest, shard);
  WriteNpy(npy, descriptors);
  const json entry = {{"index", shard.index},        {"file", FileName(npy)},
                      {"first", range.first},        {"rows", range.count},
                      {"bytes", fs::file_size(npy)}, {"sha256", Sha256OfFile(npy)}};
  const json doc = {
      {"format", internal::kShardFormat},
      {"version", internal::kStoreVersion},
      {"rows", info.names.size()},
      {"dim", info.dim},
      {"batch_size", info.batch_size},
      {"num_shards", shard.count},
      {"source", info.source},
      {"provenance", info.provenance},
      {"names_sha256", internal::NamesSha256(info.names)},
      {"shard", entry},
      {"names", std::vector<std::string>(info.names.begin() + range.first,
                                         info.names.begin() + range.first + range.count)}};
  WriteFileAtomically(ShardManifestPath(manifest, shard), doc.dump(1) + "\n");
}

std::vector<int64_t> CompleteDescriptorManifest(const std::string& manifest, int64_t num_shards) {
  using internal::Require;
  ShardSpec spec{0, num_shards};
  spec.Check();
  std::vector<int64_t> missing;
  for (spec.index = 0; spec.index < num_shards; ++spec.index) {
    if (!fs::exists(ShardManifestPath(manifest, spec))) missing.push_back(spec.index);
  }
  if (!missing.empty()) return missing;

  std::vector<ShardRecord> shards;
  for (spec.index = 0; spec.index < num_shards; ++spec.index) {
    shards.push_back(ReadShardManifest(ShardManifestPath(manifest, spec), spec));
  }
  const ShardRecord& first = shards.front();
  const int64_t rows = Require<int64_t>(first.doc, "rows", first.file);
  std::vector<std::string> names;
  json entries = json::array();
  int64_t next = 0;
  for (const ShardRecord& s : shards) {
    for (const char* key : {"source", "dim", "batch_size", "rows", "names_sha256"}) {
      const std::string d = internal::JsonDifference(Require<json>(s.doc, key, s.file),
                                                     first.doc.at(key), FileName(first.file), key);
      if (!d.empty()) {
        throw Error(s.file + " does not belong with the other shards: " + d);
      }
    }
    const int64_t at = Require<int64_t>(s.entry, "first", s.file);
    const int64_t count = Require<int64_t>(s.entry, "rows", s.file);
    if (at != next) {
      throw Error(fmt::format("{}: its rows start at {}, but the shards before it end at {} ({})",
                              s.file, at, next, at > next ? "a gap" : "an overlap"));
    }
    next += count;
    const std::string npy =
        (fs::path(s.file).parent_path() / Require<std::string>(s.entry, "file", s.file)).string();
    if (!fs::exists(npy)) throw Error(s.file + ": its descriptor file " + npy + " is missing");
    const uint64_t bytes = Require<uint64_t>(s.entry, "bytes", s.file);
    if (fs::file_size(npy) != bytes) {
      throw Error(fmt::format("{} has {} bytes, its shard manifest {} says {}", npy,
                              fs::file_size(npy), s.file, bytes));
    }
    names.insert(names.end(), s.names.begin(), s.names.end());
    entries.push_back(s.entry);
  }
  if (next != rows) {
    throw Error(fmt::format("{}: the {} shards hold {} rows, the folder has {}", manifest,
                            num_shards, next, rows));
  }
  if (internal::NamesSha256(names) != first.doc.at("names_sha256").get<std::string>()) {
    throw Error(manifest + ": the shards' names differ from the folder listing they recorded");
  }
  const json doc = {{"format", internal::kStoreFormat},
                    {"version", internal::kStoreVersion},
                    {"rows", rows},
                    {"dim", first.doc.at("dim")},
                    {"batch_size", first.doc.at("batch_size")},
                    {"num_shards", num_shards},
                    {"source", first.doc.at("source")},
                    {"provenance", first.doc.at("provenance")},
                    {"names_sha256", first.doc.at("names_sha256")},
                    {"shards", entries},
                    {"names", names}};
  WriteFileAtomically(manifest, doc.dump(1) + "\n");
  return {};
}

}  // namespace vprfilter
