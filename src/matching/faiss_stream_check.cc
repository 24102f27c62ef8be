// The bytes of a serialised FAISS index, walked before faiss::read_index sees them
// (faiss_index_check.h). FAISS 1.7.3's reader allocates what a stored count says before it reads
// the data (a vector's length, an inverted-list count), and computes tables from codebooks whose
// sizes it does not compare (PQ's ksub = 1 << nbits, HNSW-PQ's SDC table): a corrupt count is a
// terabyte allocation, a corrupt codebook a read past its end. This walk follows the layout of
// faiss/impl/index_write.cpp (v1.7.3) for the kinds vprfilter reads, and requires every count to
// fit the bytes that follow and every parameter a table is computed from to be in range.

#include <cstring>
#include <limits>

#include <fmt/format.h>

#include "matching/faiss_index_check.h"
#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

constexpr uint32_t FourCC(const char (&code)[5]) {
  return static_cast<uint32_t>(static_cast<uint8_t>(code[0])) |
         static_cast<uint32_t>(static_cast<uint8_t>(code[1])) << 8 |
         static_cast<uint32_t>(static_cast<uint8_t>(code[2])) << 16 |
         static_cast<uint32_t>(static_cast<uint8_t>(code[3])) << 24;
}

std::string Printable(uint32_t code) {
  std::string text;
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((code >> (8 * i)) & 0xff);
    text += c >= 32 && c < 127 ? std::string(1, c) : fmt::format("\\x{:02x}", c & 0xff);
  }
  return text;
}

constexpr int kMaxNesting = 8;  // an IVF quantizer inside a pre-transform inside ...
constexpr int kMaxTransforms = 16;
constexpr int32_t kMetricL2 = 1;  // faiss::METRIC_L2
constexpr uint64_t kMaxPqBits = 8;

struct Summary {
  int64_t d = 0, ntotal = 0;
  uint32_t kind = 0;
};

class StreamWalk {
 public:
  StreamWalk(const std::vector<uint8_t>& bytes, std::string what)
      : bytes_(bytes), what_(std::move(what)) {}

  void Whole() {
    Index(0);
    Require(at_ == bytes_.size(), fmt::format("{} bytes follow the index", bytes_.size() - at_));
  }

 private:
  void Require(bool ok, const std::string& problem) const {
    if (!ok) {
      throw Error(
          fmt::format("{}: its FAISS index is corrupt at byte {}: {}", what_, at_, problem));
    }
  }

  size_t Remaining() const { return bytes_.size() - at_; }

  template <typename T>
  T Read(const char* field) {
    Require(Remaining() >= sizeof(T), fmt::format("it ends inside {}", field));
    T value;
    std::memcpy(&value, bytes_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return value;
  }

  void Skip(uint64_t count, uint64_t element_bytes, const char* field) {
    Require(element_bytes == 0 || count <= Remaining() / element_bytes,
            fmt::format("{} claims {} values of {} bytes, {} bytes remain", field, count,
                        element_bytes, Remaining()));
    at_ += count * element_bytes;
  }

  // A std::vector as FAISS writes it: its length, then its elements. Returns the length.
  uint64_t Vector(uint64_t element_bytes, const char* field) {
    const uint64_t count = Read<uint64_t>(field);
    Skip(count, element_bytes, field);
    return count;
  }

  std::vector<uint64_t> SizeVector(const char* field) {
    const uint64_t count = Read<uint64_t>(field);
    const size_t start = at_;
    Skip(count, sizeof(uint64_t), field);
    std::vector<uint64_t> values(count);
    if (count > 0) std::memcpy(values.data(), bytes_.data() + start, count * sizeof(uint64_t));
    return values;
  }

  Summary Header(uint32_t kind) {
    Summary s;
    s.kind = kind;
    s.d = Read<int32_t>("the index dimension");
    s.ntotal = Read<int64_t>("the vector count");
    Read<int64_t>("the header");
    Read<int64_t>("the header");
    Read<uint8_t>("the trained flag");
    const int32_t metric = Read<int32_t>("the metric");
    Require(s.d >= 1 && s.ntotal >= 0,
            fmt::format("an index of {} vectors of dimension {}", s.ntotal, s.d));
    Require(metric == kMetricL2, fmt::format("metric {} (vprfilter builds with L2)", metric));
    return s;
  }

  Summary Index(int depth) {
    Require(depth < kMaxNesting, "indexes nested too deeply");
    const uint32_t kind = Read<uint32_t>("the index kind");
    if (kind == FourCC("IxF2")) {
      const Summary s = Header(kind);
      const uint64_t floats = Vector(sizeof(float), "the flat codes");
      Require(floats / static_cast<uint64_t>(s.d) == static_cast<uint64_t>(s.ntotal) &&
                  floats % s.d == 0,
              fmt::format("{} floats of flat codes for {} x {}", floats, s.ntotal, s.d));
      return s;
    }
    if (kind == FourCC("IxPq")) {
      const Summary s = Header(kind);
      const uint64_t code_size = Pq(s.d);
      Codes(s, code_size);
      Read<int32_t>("the PQ search type");
      Read<uint8_t>("the PQ sign flag");
      Read<int32_t>("the PQ Hamming threshold");
      return s;
    }
    if (kind == FourCC("IxSQ")) {
      const Summary s = Header(kind);
      Codes(s, Sq(s.d));
      return s;
    }
    if (kind == FourCC("IwFl")) {
      const auto [s, nlist] = IvfHeader(kind, depth);
      InvertedLists(nlist, static_cast<uint64_t>(s.d) * sizeof(float), s.ntotal);
      return s;
    }
    if (kind == FourCC("IwSq")) {
      const auto [s, nlist] = IvfHeader(kind, depth);
      const uint64_t code_size = Sq(s.d);
      Require(Read<uint64_t>("the IVF code size") == code_size, "an IVF code size not its SQ's");
      Read<uint8_t>("the residual flag");
      InvertedLists(nlist, code_size, s.ntotal);
      return s;
    }
    if (kind == FourCC("IwPQ")) {
      const auto [s, nlist] = IvfHeader(kind, depth);
      Read<uint8_t>("the residual flag");
      const uint64_t stored = Read<uint64_t>("the IVF code size");
      const uint64_t code_size = Pq(s.d);
      Require(stored == code_size, "an IVF code size not its PQ's");
      InvertedLists(nlist, code_size, s.ntotal);
      return s;
    }
    if (kind == FourCC("IxPT")) {
      const Summary s = Header(kind);
      const int32_t transforms = Read<int32_t>("the transform count");
      Require(transforms >= 0 && transforms <= kMaxTransforms,
              fmt::format("{} transforms", transforms));
      for (int32_t i = 0; i < transforms; ++i) Transform();
      Index(depth + 1);
      return s;
    }
    if (kind == FourCC("IHNf") || kind == FourCC("IHNp") || kind == FourCC("IHNs")) {
      const Summary s = Header(kind);
      Hnsw();
      const uint32_t storage_kind = kind == FourCC("IHNf")   ? FourCC("IxF2")
                                    : kind == FourCC("IHNp") ? FourCC("IxPq")
                                                             : FourCC("IxSQ");
      // FAISS casts the storage to the kind the graph's code says.
      uint32_t next = 0;
      if (Remaining() >= sizeof(next)) std::memcpy(&next, bytes_.data() + at_, sizeof(next));
      Require(next == storage_kind,
              fmt::format("an HNSW \"{}\" over a \"{}\"", Printable(kind), Printable(next)));
      Index(depth + 1);
      return s;
    }
    at_ -= sizeof(kind);
    throw Error(fmt::format(
        "{}: its FAISS index is of kind \"{}\", which vprfilter does not read (it reads Flat, PQ "
        "or SQ codes, IVF with Flat, PQ or SQ lists, HNSW, and PCA, OPQ, rotation, normalisation, "
        "centring or dimension-remapping transforms before them: docs/index.md)",
        what_, Printable(kind)));
  }

  void Codes(const Summary& s, uint64_t code_size) {
    const uint64_t bytes = Vector(1, "the codes");
    Require(bytes / code_size == static_cast<uint64_t>(s.ntotal) && bytes % code_size == 0,
            fmt::format("{} bytes of codes for {} vectors of {}", bytes, s.ntotal, code_size));
  }

  // Returns the code size. FAISS computes ksub = 1 << nbits and, for HNSW-PQ, an M x ksub x ksub
  // table from these numbers right after reading them.
  uint64_t Pq(int64_t d) {
    const uint64_t pq_d = Read<uint64_t>("the PQ dimension");
    const uint64_t m = Read<uint64_t>("the PQ part count");
    const uint64_t nbits = Read<uint64_t>("the PQ bits");
    Require(pq_d == static_cast<uint64_t>(d) && m >= 1 && pq_d % m == 0,
            fmt::format("a PQ of {} parts over {} dimensions for an index of {}", m, pq_d, d));
    Require(
        nbits >= 1 && nbits <= kMaxPqBits,
        fmt::format("PQ codes of {} bits per part (vprfilter reads 1 to {})", nbits, kMaxPqBits));
    const uint64_t centroids = Vector(sizeof(float), "the PQ centroids");
    Require(centroids == pq_d << nbits,
            fmt::format("{} PQ centroid values where {} x {} are needed", centroids, pq_d,
                        uint64_t{1} << nbits));
    return (nbits * m + 7) / 8;
  }

  // Returns the code size of the quantizer's type (faiss::ScalarQuantizer::set_derived_sizes).
  uint64_t Sq(int64_t d) {
    const int32_t type = Read<int32_t>("the SQ type");
    Read<int32_t>("the SQ range statistic");
    Read<float>("the SQ range argument");
    const uint64_t sq_d = Read<uint64_t>("the SQ dimension");
    Read<uint64_t>("the SQ code size");
    Vector(sizeof(float), "the SQ ranges");
    Require(sq_d == static_cast<uint64_t>(d),
            fmt::format("an SQ of dimension {} for an index of {}", sq_d, d));
    switch (type) {
      case 0:  // QT_8bit
      case 2:  // QT_8bit_uniform
      case 5:  // QT_8bit_direct
        return sq_d;
      case 1:  // QT_4bit
      case 3:  // QT_4bit_uniform
        return (sq_d + 1) / 2;
      case 4:  // QT_fp16
        return 2 * sq_d;
      case 6:  // QT_6bit
        return (sq_d * 6 + 7) / 8;
      default:
        Require(false, fmt::format("the unknown SQ type {}", type));
        return 0;
    }
  }

  std::pair<Summary, uint64_t> IvfHeader(uint32_t kind, int depth) {
    const Summary s = Header(kind);
    const uint64_t nlist = Read<uint64_t>("the IVF list count");
    Read<uint64_t>("the IVF nprobe");
    const Summary quantizer = Index(depth + 1);
    // The quantizer's centroids are in the file, which bounds the lists FAISS allocates.
    Require(nlist >= 1 && quantizer.ntotal == static_cast<int64_t>(nlist) && quantizer.d == s.d,
            fmt::format("{} IVF lists over a quantizer of {} centroids of dimension {}", nlist,
                        quantizer.ntotal, quantizer.d));
    Require(Read<uint8_t>("the direct map type") == 0, "an IVF direct map");
    Require(Vector(sizeof(int64_t), "the direct map") == 0, "an IVF direct map");
    return {s, nlist};
  }

  void InvertedLists(uint64_t nlist, uint64_t code_size, int64_t ntotal) {
    const uint32_t kind = Read<uint32_t>("the inverted lists kind");
    Require(kind == FourCC("ilar"),
            fmt::format("inverted lists \"{}\" (vprfilter reads lists held in the file)",
                        Printable(kind)));
    const uint64_t lists = Read<uint64_t>("the inverted list count");
    const uint64_t lists_code_size = Read<uint64_t>("the inverted lists' code size");
    Require(lists == nlist && lists_code_size == code_size,
            fmt::format("{} inverted lists of {}-byte codes for {} of {}", lists, lists_code_size,
                        nlist, code_size));
    const uint32_t layout = Read<uint32_t>("the list size layout");
    std::vector<uint64_t> sizes(nlist, 0);
    if (layout == FourCC("full")) {
      const std::vector<uint64_t> stored = SizeVector("the list sizes");
      Require(stored.size() == nlist,
              fmt::format("{} list sizes for {} lists", stored.size(), nlist));
      sizes = stored;
    } else if (layout == FourCC("sprs")) {
      const std::vector<uint64_t> pairs = SizeVector("the list sizes");
      Require(pairs.size() % 2 == 0, "an odd number of sparse list sizes");
      for (size_t i = 0; i < pairs.size(); i += 2) {
        Require(pairs[i] < nlist, fmt::format("a size for list {} of {}", pairs[i], nlist));
        sizes[pairs[i]] = pairs[i + 1];
      }
    } else {
      Require(false, fmt::format("the list size layout \"{}\"", Printable(layout)));
    }
    uint64_t total = 0;
    for (uint64_t l = 0; l < nlist; ++l) {
      Skip(sizes[l], code_size + sizeof(int64_t), "an inverted list");
      total += sizes[l];
    }
    Require(total == static_cast<uint64_t>(ntotal),
            fmt::format("lists of {} ids for {} vectors", total, ntotal));
  }

  void Transform() {
    const uint32_t kind = Read<uint32_t>("the transform kind");
    const bool linear = kind == FourCC("rrot") || kind == FourCC("Pcam") || kind == FourCC("LTra");
    if (kind == FourCC("Pcam")) {
      Read<float>("the PCA eigenvalue power");
      Read<float>("the PCA epsilon");
      Read<uint8_t>("the PCA rotation flag");
      Read<int32_t>("the PCA bins");
      Vector(sizeof(float), "the PCA mean");
      Vector(sizeof(float), "the PCA eigenvalues");
      Vector(sizeof(float), "the PCA matrix");
    }
    if (linear) {
      Read<uint8_t>("the bias flag");
      Vector(sizeof(float), "the transform matrix");
      Vector(sizeof(float), "the transform bias");
    } else if (kind == FourCC("RmDT")) {
      Vector(sizeof(int32_t), "the dimension map");
    } else if (kind == FourCC("VNrm")) {
      Read<float>("the normalisation norm");
    } else if (kind == FourCC("VCnt")) {
      Vector(sizeof(float), "the centring mean");
    } else {
      at_ -= sizeof(kind);
      Require(false, fmt::format("the transform kind \"{}\" (vprfilter reads PCA, OPQ, rotation, "
                                 "normalisation, centring and dimension remapping)",
                                 Printable(kind)));
    }
    Read<int32_t>("the transform input dimension");
    Read<int32_t>("the transform output dimension");
    Read<uint8_t>("the transform trained flag");
  }

  void Hnsw() {
    Vector(sizeof(double), "the HNSW level probabilities");
    Vector(sizeof(int32_t), "the HNSW neighbour table");
    Vector(sizeof(int32_t), "the HNSW levels");
    Vector(sizeof(uint64_t), "the HNSW offsets");
    Vector(sizeof(int32_t), "the HNSW neighbours");
    for (const char* field :
         {"the HNSW entry point", "the HNSW top level", "the HNSW construction breadth",
          "the HNSW search breadth", "the HNSW beam"}) {
      Read<int32_t>(field);
    }
  }

  const std::vector<uint8_t>& bytes_;
  std::string what_;
  size_t at_ = 0;
};

}  // namespace

void CheckIndexStream(const std::vector<uint8_t>& bytes, const std::string& what) {
  StreamWalk(bytes, what).Whole();
}

}  // namespace vprfilter::internal
