// The place database file (docs/formats.md, "Place database"):
//   offset 0   8 bytes  magic "VPRFILDB"
//          8   4        format version (uint32, little endian) = 2 (1: no index; still read)
//         12   4        reserved, 0
//         16   8        header length H (uint64)
//         24   H        header: a UTF-8 JSON object (sizes, identity, names, metadata, index)
//                       zero padding to a multiple of 64 bytes (aligned descriptor rows)
//              N*D*4    descriptors, float32 little endian, row-major
//              B        version 2: the FAISS index (faiss::write_index), B = header index_bytes
//   end - 32   32       SHA-256 of every byte before it
// Sizes are checked against the file's length before anything is allocated. Loading maps the
// file; the descriptors are used where they are in it (hence their alignment).

#include <openssl/evp.h>

#include <algorithm>
#include <bit>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>

#include <fmt/format.h>

#include "core/mapped_file.h"
#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/facade/place_database.h"
#include "vprfilter/matching/cosine_distance.h"

namespace vprfilter {
namespace {

static_assert(std::endian::native == std::endian::little,
              "the database file stores little-endian values as they are in memory");

constexpr char kMagic[8] = {'V', 'P', 'R', 'F', 'I', 'L', 'D', 'B'};
constexpr uint32_t kVersion = 2;
constexpr uint32_t kOldestVersion = 1;  // before indexes: read as a database without one
constexpr uint64_t kFixedHeader = 24;
constexpr uint64_t kAlignment = 64;
constexpr uint64_t kDigestSize = 32;
// Bytes a loading pass (checksum, norms) reads before releasing them.
constexpr uint64_t kPassChunk = uint64_t{64} << 20;
// A header beyond this is not a database of ours: refuse before allocating it.
constexpr uint64_t kMaxHeader = uint64_t{1} << 30;

class Sha256 {
 public:
  Sha256() : context_(EVP_MD_CTX_new(), &EVP_MD_CTX_free) {
    if (!context_ || EVP_DigestInit_ex(context_.get(), EVP_sha256(), nullptr) != 1) {
      throw Error("OpenSSL could not start a SHA-256 digest");
    }
  }
  void Update(const void* data, size_t size) {
    if (size > 0 && EVP_DigestUpdate(context_.get(), data, size) != 1) {
      throw Error("OpenSSL SHA-256 update failed");
    }
  }
  std::string Final() {
    unsigned char digest[EVP_MAX_MD_SIZE];
    unsigned int length = 0;
    if (EVP_DigestFinal_ex(context_.get(), digest, &length) != 1 || length != kDigestSize) {
      throw Error("OpenSSL SHA-256 final failed");
    }
    return std::string(reinterpret_cast<char*>(digest), length);
  }

 private:
  std::unique_ptr<EVP_MD_CTX, decltype(&EVP_MD_CTX_free)> context_;
};

std::string Hex(const std::string& bytes) {
  static const char* digits = "0123456789abcdef";
  std::string hex;
  for (unsigned char c : bytes) {
    hex += digits[c >> 4];
    hex += digits[c & 15];
  }
  return hex;
}

uint64_t Padding(uint64_t header_length) {
  const uint64_t used = kFixedHeader + header_length;
  return (kAlignment - used % kAlignment) % kAlignment;
}

// Writes and hashes at once.
class HashingWriter {
 public:
  explicit HashingWriter(std::ofstream& out) : out_(out) {}
  void Write(const void* data, size_t size) {
    out_.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
    hash_.Update(data, size);
  }
  std::string Digest() { return hash_.Final(); }

 private:
  std::ofstream& out_;
  Sha256 hash_;
};

}  // namespace

void PlaceDatabase::Save(const std::string& path) const {
  if (dim_ < 1) throw Error("PlaceDatabase::Save " + path + ": the database has no dimension");
  const nlohmann::json header = {{"format", "vprfilter place database"},
                                 {"num_references", size()},
                                 {"dim", dim_},
                                 {"identity", DescriptorIdentityToJson(identity_)},
                                 {"describer", describer_},
                                 {"names", names_},
                                 {"tool_version", ToolkitVersion()},
                                 {"metadata", metadata_}};
  std::vector<uint8_t> index_bytes;
  if (index_) index_bytes = index_->Serialize();
  nlohmann::json full = header;
  full["index"] = index_ ? index_->info() : nlohmann::json(nullptr);
  full["index_bytes"] = index_bytes.size();
  const std::string text = full.dump();
  const uint64_t header_length = text.size();
  AtomicFileWriter writer(path);
  HashingWriter out(writer.stream());
  out.Write(kMagic, sizeof(kMagic));
  const uint32_t version = kVersion, reserved = 0;
  out.Write(&version, sizeof(version));
  out.Write(&reserved, sizeof(reserved));
  out.Write(&header_length, sizeof(header_length));
  out.Write(text.data(), text.size());
  const std::string zeros(Padding(header_length), '\0');
  out.Write(zeros.data(), zeros.size());
  out.Write(descriptors(), static_cast<size_t>(size() * dim_) * sizeof(float));
  out.Write(index_bytes.data(), index_bytes.size());
  const std::string digest = out.Digest();
  writer.stream().write(digest.data(), static_cast<std::streamsize>(digest.size()));
  writer.Commit();
}

PlaceDatabase PlaceDatabase::Load(const std::string& path) {
  const std::string where = "place database " + path;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw Error(where + " does not exist or is not a file");
  }
  const uint64_t file_size = std::filesystem::file_size(path, ec);
  if (ec) throw Error(where + ": cannot read its size: " + ec.message());
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(where + ": cannot open it");
  if (file_size < kFixedHeader + kDigestSize) {
    throw Error(where + " is truncated or not a database (" + std::to_string(file_size) +
                " bytes)");
  }
  char fixed[kFixedHeader];
  in.read(fixed, sizeof(fixed));
  if (std::memcmp(fixed, kMagic, sizeof(kMagic)) != 0) {
    throw Error(where + " is not a vprfilter place database (wrong magic bytes)");
  }
  uint32_t version = 0;
  uint64_t header_length = 0;
  std::memcpy(&version, fixed + 8, sizeof(version));
  std::memcpy(&header_length, fixed + 16, sizeof(header_length));
  if (version < kOldestVersion || version > kVersion) {
    throw Error(where + " has format version " + std::to_string(version) + "; this build reads " +
                "versions " + std::to_string(kOldestVersion) + " to " + std::to_string(kVersion));
  }
  if (header_length > kMaxHeader || header_length > file_size - kFixedHeader - kDigestSize) {
    throw Error(where + " is truncated or corrupt (header of " + std::to_string(header_length) +
                " bytes in a file of " + std::to_string(file_size) + ")");
  }
  std::string text(header_length, '\0');
  in.read(text.data(), static_cast<std::streamsize>(header_length));
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": the header is not valid JSON (" + std::string(e.what()) + ")");
  }
  int64_t n = 0, dim = 0;
  std::vector<std::string> names;
  DescriptorIdentity identity;
  nlohmann::json metadata, index_info, describer;
  uint64_t index_bytes = 0;
  try {
    n = header.at("num_references").get<int64_t>();
    dim = header.at("dim").get<int64_t>();
    names = header.at("names").get<std::vector<std::string>>();
    identity = DescriptorIdentityFromJson(header.at("identity"), where);
    metadata = header.value("metadata", nlohmann::json::object());
    describer = header.value("describer", nlohmann::json(nullptr));
    // Files written before the describer was a field of its own kept it in the metadata.
    if (describer.is_null() && metadata.is_object() && metadata.contains("describer")) {
      describer = metadata.at("describer");
      metadata.erase("describer");
    }
    if (version >= 2) {
      index_info = header.at("index");
      index_bytes = header.at("index_bytes").get<uint64_t>();
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": malformed header (" + std::string(e.what()) + ")");
  }
  if (n < 0 || dim < 1 || static_cast<int64_t>(names.size()) != n) {
    throw Error(where + ": inconsistent header (" + std::to_string(n) + " references, " +
                std::to_string(names.size()) + " names, dim " + std::to_string(dim) + ")");
  }
  const uint64_t limit = std::numeric_limits<uint64_t>::max() / sizeof(float);
  if (static_cast<uint64_t>(n) > limit / static_cast<uint64_t>(dim)) {
    throw Error(where + ": " + std::to_string(n) + " x " + std::to_string(dim) +
                " descriptors overflow");
  }
  const uint64_t data_bytes = static_cast<uint64_t>(n) * dim * sizeof(float);
  if (index_bytes > file_size || index_info.is_null() != (index_bytes == 0)) {
    throw Error(where + ": inconsistent header (index of " + std::to_string(index_bytes) +
                " bytes, index description " + index_info.dump() + ")");
  }
  const uint64_t expected = kFixedHeader + header_length + Padding(header_length) + data_bytes +
                            index_bytes + kDigestSize;
  if (data_bytes > file_size || expected != file_size) {
    throw Error(where + " is truncated or corrupt: its header promises " +
                std::to_string(expected) + " bytes, the file has " + std::to_string(file_size));
  }
  in.close();
  // The whole file mapped: the checksum is verified over the mapping before any value is trusted,
  // and the descriptors stay there. Every pass releases its pages as it goes, so loading a map
  // larger than memory does not leave it resident.
  auto mapping = std::make_shared<const internal::MappedFile>(path, file_size);
  const unsigned char* bytes = mapping->bytes();
  Sha256 hash;
  for (uint64_t done = 0; done < file_size - kDigestSize;) {
    const uint64_t take = std::min<uint64_t>(kPassChunk, file_size - kDigestSize - done);
    hash.Update(bytes + done, take);
    mapping->Release(done, take);
    done += take;
  }
  const std::string stored(reinterpret_cast<const char*>(bytes) + file_size - kDigestSize,
                           kDigestSize);
  const std::string computed = hash.Final();
  if (stored != computed) {
    throw Error(where + " is corrupt: SHA-256 " + Hex(computed) + " differs from the stored " +
                Hex(stored));
  }
  PlaceDatabase database(dim, identity);
  if (!describer.is_null()) {
    // Checked here, so that a record Localizer::Open cannot read is refused at load.
    Describer::OptionsFromJson(describer, where + ": describer");
    database.describer_ = std::move(describer);
  }
  database.metadata_ = metadata.is_object() ? metadata : nlohmann::json::object();
  database.names_ = std::move(names);
  const uint64_t data_offset = kFixedHeader + header_length + Padding(header_length);
  // Rows at a 64-byte aligned offset of a page-aligned mapping: aligned floats.
  database.mapped_ = reinterpret_cast<const float*>(bytes + data_offset);
  database.mapping_ = mapping;
  const int64_t rows_per_pass = std::max<int64_t>(1, kPassChunk / (dim * sizeof(float)));
  for (int64_t first = 0; first < n; first += rows_per_pass) {
    const int64_t count = std::min(rows_per_pass, n - first);
    const std::vector<float> inverse = InverseRowNorms(database.mapped_ + first * dim, count, dim,
                                                       database.norms_.zero_norm_count);
    database.norms_.inverse.insert(database.norms_.inverse.end(), inverse.begin(), inverse.end());
    mapping->Release(data_offset + first * dim * sizeof(float), count * dim * sizeof(float));
  }
  if (index_bytes > 0) {
    const unsigned char* index_start = bytes + data_offset + data_bytes;
    std::vector<uint8_t> index_copy(index_start, index_start + index_bytes);
    mapping->Release(data_offset + data_bytes, index_bytes);
    auto index = std::make_shared<PlaceIndex>(
        PlaceIndex::Deserialize(std::move(index_copy), index_info, where));
    if (index->size() != n || index->dim() != dim) {
      throw Error(fmt::format(
          "{}: its index holds {} references of length {}, the database {} of length {}", where,
          index->size(), index->dim(), n, dim));
    }
    database.index_ = std::move(index);
  }
  return database;
}

}  // namespace vprfilter
