#include "mat_file_check.h"

#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <vector>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

constexpr size_t kHeaderBytes = 128;
constexpr uint32_t kMatrix = 14;      // miMATRIX: its data is sub-elements
constexpr uint32_t kCompressed = 15;  // miCOMPRESSED: zlib data, not padded
constexpr int kMaxDepth = 32;

class ElementWalker {
 public:
  ElementWalker(const std::vector<char>& bytes, bool swap, const std::string& what)
      : bytes_(bytes), swap_(swap), what_(what) {}

  // The elements in [begin, end), recursing into matrices.
  void Walk(size_t begin, size_t end, int depth) const {
    if (depth > kMaxDepth) {
      throw Error(what_ + ": MATLAB elements nested deeper than " + std::to_string(kMaxDepth));
    }
    size_t at = begin;
    while (at < end) {
      if (end - at < 8) {
        // Trailing bytes shorter than a tag: padding at the very end, if anything.
        return;
      }
      const uint32_t type = Word(at), size = Word(at + 4);
      if ((type >> 16) != 0) {  // small element: up to 4 bytes inside the tag itself
        if ((type >> 16) > 4) Fail(at, type >> 16, 4);
        at += 8;
        continue;
      }
      const size_t available = end - at - 8;
      if (size > available) Fail(at, size, available);
      if (type == kMatrix) Walk(at + 8, at + 8 + size, depth + 1);
      size_t next = at + 8 + size;
      if (type != kCompressed) next += (8 - size % 8) % 8;  // padded to 8 bytes
      at = next;
    }
  }

 private:
  uint32_t Word(size_t at) const {
    uint32_t w;
    std::memcpy(&w, bytes_.data() + at, 4);
    return swap_ ? __builtin_bswap32(w) : w;
  }

  [[noreturn]] void Fail(size_t at, uint64_t declared, uint64_t available) const {
    throw Error(what_ + ": corrupt MATLAB file: the element at byte " + std::to_string(at) +
                " declares " + std::to_string(declared) + " bytes, its container holds " +
                std::to_string(available));
  }

  const std::vector<char>& bytes_;
  bool swap_;
  const std::string& what_;
};

}  // namespace

void CheckMatElementSizes(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(what + ": cannot be opened");
  const std::vector<char> bytes((std::istreambuf_iterator<char>(in)),
                                std::istreambuf_iterator<char>());
  if (bytes.size() < kHeaderBytes) return;  // not v5 (v4 has no header): matio decides
  // Bytes 126-127: "IM" as written by the machine that wrote the file; version 0x0100 (v5).
  const char* endian = bytes.data() + 126;
  const bool native = endian[0] == 'I' && endian[1] == 'M';
  const bool swapped = endian[0] == 'M' && endian[1] == 'I';
  if (!native && !swapped) return;
  uint16_t version;
  std::memcpy(&version, bytes.data() + 124, 2);
  if (swapped) version = __builtin_bswap16(version);
  if (version != 0x0100) return;  // 0x0200: v7.3, HDF5
  ElementWalker(bytes, swapped, what).Walk(kHeaderBytes, bytes.size(), 0);
}

}  // namespace vprfilter::internal
