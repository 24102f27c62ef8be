#include "mat_file_check.h"

#include <zlib.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <vector>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

constexpr size_t kHeaderBytes = 128;
constexpr uint32_t kInt32 = 5;        // miINT32: a matrix's dimensions
constexpr uint32_t kMatrix = 14;      // miMATRIX: its data is sub-elements
constexpr uint32_t kCompressed = 15;  // miCOMPRESSED: a zlib stream of elements, not padded
constexpr uint32_t kSparseClass = 5;  // mxSPARSE_CLASS
constexpr int kMaxDepth = 32;
// Of a compressed element, the first bytes are kept for the walk (the tags of a matrix's flags,
// dimensions, name and the start of its data); the rest is only counted.
constexpr size_t kKeptInflated = 1 << 16;

// The elements of a byte range: tags are checked against the range's end (`end`, which may lie
// beyond the bytes held when only a prefix of an inflated stream is kept).
class ElementWalker {
 public:
  ElementWalker(const std::vector<char>& bytes, bool swap, const std::string& what)
      : bytes_(bytes), swap_(swap), what_(what) {}

  // `in_matrix`: the range is a matrix's sub-elements (flags, dimensions, name, data).
  void Walk(size_t begin, size_t end, int depth, bool in_matrix) const {
    if (depth > kMaxDepth) {
      throw Error(what_ + ": MATLAB elements nested deeper than " + std::to_string(kMaxDepth));
    }
    size_t at = begin;
    int index = 0;  // position among a matrix's sub-elements
    uint32_t matrix_class = 0;
    while (at < end && at + 8 <= bytes_.size()) {
      if (end - at < 8) return;  // padding at the very end
      const uint32_t type = Word(at), size = Word(at + 4);
      if ((type >> 16) != 0) {  // small element: up to 4 bytes inside the tag itself
        if ((type >> 16) > 4) Fail(at, type >> 16, 4);
        at += 8;
        ++index;
        continue;
      }
      const size_t available = end - at - 8;
      if (size > available) Fail(at, size, available);
      if (in_matrix && index == 0 && size >= 4 && at + 12 <= bytes_.size()) {
        matrix_class = Word(at + 8) & 0xff;  // array flags: the class in the low byte
      }
      if (in_matrix && index == 1 && type == kInt32 && matrix_class != kSparseClass) {
        CheckDimensions(at, size, end);
      }
      if (type == kMatrix) Walk(at + 8, at + 8 + size, depth + 1, true);
      if (type == kCompressed && at + 8 + size <= bytes_.size()) {
        Inflated(at + 8, size, depth);
      }
      size_t next = at + 8 + size;
      if (type != kCompressed) next += (8 - size % 8) % 8;  // padded to 8 bytes
      at = next;
      ++index;
    }
  }

 private:
  uint32_t Word(size_t at) const {
    uint32_t w;
    std::memcpy(&w, bytes_.data() + at, 4);
    return swap_ ? __builtin_bswap32(w) : w;
  }

  // A dense matrix holds every element, each at least one byte (MATLAB may store them in a
  // smaller type), in what is left of its matrix after the dimensions: matio allocates the
  // product of the dimensions times the class's size before reading.
  void CheckDimensions(size_t at, uint32_t size, size_t end) const {
    uint64_t elements = 1;
    for (size_t d = 0; d + 4 <= size && at + 8 + d + 4 <= bytes_.size(); d += 4) {
      const uint64_t dim = Word(at + 8 + d);
      if (dim != 0 && elements > UINT64_MAX / dim)
        elements = UINT64_MAX;
      else
        elements *= dim;
    }
    const uint64_t left = end - at;
    if (elements > left) {
      throw Error(what_ + ": corrupt MATLAB file: the matrix at byte " + std::to_string(at) +
                  " declares " + std::to_string(elements) + " elements, its element holds " +
                  std::to_string(left) + " bytes");
    }
  }

  // Inflates a compressed element: its first kKeptInflated bytes are walked, the rest counted, so
  // that the tags are checked against the true inflated size without holding all of it.
  void Inflated(size_t begin, size_t size, int depth) const {
    z_stream z{};
    if (inflateInit(&z) != Z_OK) throw Error(what_ + ": zlib cannot start");
    z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(bytes_.data() + begin));
    z.avail_in = static_cast<uInt>(size);
    std::vector<char> kept;
    std::vector<char> chunk(1 << 16);
    size_t total = 0;
    int status = Z_OK;
    while (status == Z_OK) {
      z.next_out = reinterpret_cast<Bytef*>(chunk.data());
      z.avail_out = static_cast<uInt>(chunk.size());
      status = inflate(&z, Z_NO_FLUSH);
      const size_t produced = chunk.size() - z.avail_out;
      const size_t keep = std::min(produced, kKeptInflated - kept.size());
      kept.insert(kept.end(), chunk.begin(), chunk.begin() + keep);
      total += produced;
      if (produced == 0 && status == Z_OK) break;  // no progress: truncated input
    }
    inflateEnd(&z);
    // A damaged stream is matio's to report; what it did inflate is still checked.
    ElementWalker(kept, swap_, what_).Walk(0, total, depth + 1, false);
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
  // The 128-byte header: text, then at 124 the version (0x0100: v5; 0x0200: v7.3, whose rest is
  // HDF5 and the HDF5 library's to check) and at 126 "IM" as the writing machine stored it. A file
  // without it would go to matio's v4 reader, which allocates whatever its first bytes say (found
  // by fuzzing); MATLAB has not written v4 files by default since 1996.
  const std::string expected =
      " is not a readable MATLAB .mat file (expected the 128-byte header of a v5 or v7.3 file)";
  if (bytes.size() < kHeaderBytes) throw Error(what + expected);
  const char* endian = bytes.data() + 126;
  const bool native = endian[0] == 'I' && endian[1] == 'M';
  const bool swapped = endian[0] == 'M' && endian[1] == 'I';
  if (!native && !swapped) throw Error(what + expected);
  uint16_t version;
  std::memcpy(&version, bytes.data() + 124, 2);
  if (swapped) version = __builtin_bswap16(version);
  if (version == 0x0200) return;
  if (version != 0x0100) throw Error(what + expected);
  ElementWalker(bytes, swapped, what).Walk(kHeaderBytes, bytes.size(), 0, false);
}

}  // namespace vprfilter::internal
