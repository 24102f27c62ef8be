// A place database file (docs/formats.md, "Place database"): header, names, descriptors, the
// optional FAISS index, and a search over what loaded.
//
// The file ends with the SHA-256 of every byte before it, so almost every mutation would stop at
// the checksum. Each input is therefore loaded twice: as it is (the checksum check itself), and
// with its last 32 bytes replaced by the digest of the rest, which takes the mutated header,
// names, descriptors and FAISS index past the checksum to the parsers behind it.
#include <openssl/evp.h>

#include <algorithm>
#include <vector>

#include "fuzz_support.h"
#include "vprfilter/facade/place_database.h"

namespace {

constexpr size_t kDigestBytes = 32;

// `data` with its trailing digest recomputed (inputs shorter than a digest are returned as
// they are).
std::vector<uint8_t> WithValidChecksum(const uint8_t* data, size_t size) {
  std::vector<uint8_t> fixed(data, data + size);
  if (size < kDigestBytes) return fixed;
  unsigned int length = 0;
  if (EVP_Digest(data, size - kDigestBytes, fixed.data() + size - kDigestBytes, &length,
                 EVP_sha256(), nullptr) != 1 ||
      length != kDigestBytes) {
    __builtin_trap();  // OpenSSL failing on memory input is not a finding of ours
  }
  return fixed;
}

void LoadAndSearch(const uint8_t* data, size_t size) {
  using namespace vprfilter;
  const std::string path = fuzz::WriteInput(data, size, ".vprdb");
  fuzz::ExpectOnlyErrors([&] {
    const PlaceDatabase database = PlaceDatabase::Load(path);
    if (database.size() == 0 || database.dim() <= 0 || database.dim() > 4096) return;
    const std::vector<float> query(database.dim(), 0.5f);
    database.Search(query.data(), 1);
  });
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  LoadAndSearch(data, size);
  const std::vector<uint8_t> fixed = WithValidChecksum(data, size);
  if (!std::equal(fixed.begin(), fixed.end(), data)) LoadAndSearch(fixed.data(), fixed.size());
  return 0;
}
