#include "matching/faiss_index_check.h"

#include <cxxabi.h>
#include <faiss/IndexFlat.h>
#include <faiss/IndexHNSW.h>
#include <faiss/IndexIVFFlat.h>
#include <faiss/IndexIVFPQ.h>
#include <faiss/IndexPQ.h>
#include <faiss/IndexPreTransform.h>
#include <faiss/IndexScalarQuantizer.h>
#include <faiss/VectorTransform.h>
#include <faiss/invlists/InvertedLists.h>

#include <cstdlib>
#include <limits>
#include <memory>
#include <typeinfo>

#include <fmt/format.h>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

enum class IndexKind { kFlat, kPq, kSq, kIvfFlat, kIvfPq, kIvfSq, kHnsw, kPreTransform, kOther };

// Exact types: a subclass may hold state of its own that nothing here checks.
IndexKind KindOf(const faiss::Index& index) {
  const std::type_info& t = typeid(index);
  if (t == typeid(faiss::IndexFlat) || t == typeid(faiss::IndexFlatL2) ||
      t == typeid(faiss::IndexFlatIP)) {
    return IndexKind::kFlat;
  }
  if (t == typeid(faiss::IndexPQ)) return IndexKind::kPq;
  if (t == typeid(faiss::IndexScalarQuantizer)) return IndexKind::kSq;
  if (t == typeid(faiss::IndexIVFFlat)) return IndexKind::kIvfFlat;
  if (t == typeid(faiss::IndexIVFPQ)) return IndexKind::kIvfPq;
  if (t == typeid(faiss::IndexIVFScalarQuantizer)) return IndexKind::kIvfSq;
  if (t == typeid(faiss::IndexHNSWFlat) || t == typeid(faiss::IndexHNSWPQ) ||
      t == typeid(faiss::IndexHNSWSQ)) {
    return IndexKind::kHnsw;
  }
  if (t == typeid(faiss::IndexPreTransform)) return IndexKind::kPreTransform;
  return IndexKind::kOther;
}

bool IsCheckedTransform(const faiss::VectorTransform& transform) {
  const std::type_info& t = typeid(transform);
  // LinearTransform's subclasses (PCA, OPQ, random rotation) apply A and b only.
  return dynamic_cast<const faiss::LinearTransform*>(&transform) != nullptr ||
         t == typeid(faiss::NormalizationTransform) || t == typeid(faiss::CenteringTransform) ||
         t == typeid(faiss::RemapDimensionsTransform);
}

template <typename T>
std::string TypeName(const T& object) {
  int status = 0;
  std::unique_ptr<char, decltype(&std::free)> name(
      abi::__cxa_demangle(typeid(object).name(), nullptr, nullptr, &status), &std::free);
  return status == 0 && name ? name.get() : typeid(object).name();
}

// HNSW-PQ computes a part x 2^bits x 2^bits table on loading: 8 bits keep it within 256 KiB
// per part.
constexpr size_t kMaxPqBits = 8;

// The product quantizer of an index of a checked kind, or nullptr.
const faiss::ProductQuantizer* PqOf(const faiss::Index& index) {
  if (const auto* pq = dynamic_cast<const faiss::IndexPQ*>(&index)) return &pq->pq;
  if (const auto* ivfpq = dynamic_cast<const faiss::IndexIVFPQ*>(&index)) return &ivfpq->pq;
  return nullptr;
}

// The scalar quantizer of an index of a checked kind, or nullptr.
const faiss::ScalarQuantizer* SqOf(const faiss::Index& index) {
  if (const auto* sq = dynamic_cast<const faiss::IndexScalarQuantizer*>(&index)) return &sq->sq;
  if (const auto* ivfsq = dynamic_cast<const faiss::IndexIVFScalarQuantizer*>(&index)) {
    return &ivfsq->sq;
  }
  return nullptr;
}

constexpr const char* kCheckedKinds =
    "Flat, PQ or SQ codes, IVF with Flat, PQ or SQ lists, HNSW over Flat, PQ or SQ storage, "
    "after PCA, OPQ, rotation, normalisation, centring or dimension-remapping transforms";

void CheckKind(const faiss::Index& index, const std::string& what, const std::string& part) {
  const auto refuse = [&](const std::string& type) {
    throw Error(fmt::format(
        "{}: {} is a FAISS {}, a kind vprfilter does not check when reading (it reads {}: "
        "docs/index.md)",
        what, part, type, kCheckedKinds));
  };
  switch (KindOf(index)) {
    case IndexKind::kOther:
      refuse(TypeName(index));
      break;
    case IndexKind::kPreTransform: {
      const auto& pre = static_cast<const faiss::IndexPreTransform&>(index);
      for (size_t i = 0; i < pre.chain.size(); ++i) {
        if (pre.chain[i] == nullptr) refuse("pre-transform with an empty transform");
        if (!IsCheckedTransform(*pre.chain[i])) {
          refuse("pre-transform whose transform " + std::to_string(i) + " is a " +
                 TypeName(*pre.chain[i]));
        }
      }
      if (pre.index == nullptr) refuse("pre-transform without an index");
      CheckKind(*pre.index, what, part + " (after its transforms)");
      break;
    }
    case IndexKind::kIvfFlat:
    case IndexKind::kIvfPq:
    case IndexKind::kIvfSq: {
      const auto& ivf = static_cast<const faiss::IndexIVF&>(index);
      if (ivf.quantizer == nullptr) refuse("IVF index without a coarse quantizer");
      CheckKind(*ivf.quantizer, what, part + "'s coarse quantizer");
      if (ivf.invlists == nullptr || typeid(*ivf.invlists) != typeid(faiss::ArrayInvertedLists)) {
        refuse("IVF index whose lists are not in memory (" +
               (ivf.invlists ? TypeName(*ivf.invlists) : std::string("none")) + ")");
      }
      break;
    }
    case IndexKind::kHnsw: {
      const auto& hnsw = static_cast<const faiss::IndexHNSW&>(index);
      if (hnsw.storage == nullptr) refuse("HNSW index without storage");
      const IndexKind storage = KindOf(*hnsw.storage);
      if (storage != IndexKind::kFlat && storage != IndexKind::kPq && storage != IndexKind::kSq) {
        refuse("HNSW index over a " + TypeName(*hnsw.storage));
      }
      if (hnsw.reconstruct_from_neighbors != nullptr) refuse("HNSW index with reconstruction");
      break;
    }
    case IndexKind::kFlat:
    case IndexKind::kPq:
    case IndexKind::kSq:
      break;
  }
  if (const faiss::ProductQuantizer* pq = PqOf(index); pq && pq->nbits > kMaxPqBits) {
    throw Error(fmt::format("{}: {} has PQ codes of {} bits per part; vprfilter reads 1 to {}",
                            what, part, pq->nbits, kMaxPqBits));
  }
}

// Collects the check's findings in one message format: "<what>: its FAISS index is corrupt:
// <part> <problem>".
class Checker {
 public:
  explicit Checker(std::string what) : what_(std::move(what)) {}

  void Require(bool ok, const std::string& part, const std::string& problem) const {
    if (!ok) throw Error(what_ + ": its FAISS index is corrupt: " + part + " " + problem);
  }

  void Index(const faiss::Index& index, const std::string& part) const {
    Require(index.d >= 1, part, fmt::format("has dimension {}", index.d));
    Require(index.ntotal >= 0, part, fmt::format("holds {} vectors", index.ntotal));
    Require(index.is_trained, part, "is not trained");
    Require(index.metric_type == faiss::METRIC_L2, part,
            "does not use the L2 metric vprfilter builds with");
    switch (KindOf(index)) {
      case IndexKind::kFlat:
      case IndexKind::kPq:
      case IndexKind::kSq:
        Codes(static_cast<const faiss::IndexFlatCodes&>(index), part);
        break;
      case IndexKind::kIvfFlat:
      case IndexKind::kIvfPq:
      case IndexKind::kIvfSq:
        Ivf(static_cast<const faiss::IndexIVF&>(index), part);
        break;
      case IndexKind::kHnsw:
        Hnsw(static_cast<const faiss::IndexHNSW&>(index), part);
        break;
      case IndexKind::kPreTransform:
        PreTransform(static_cast<const faiss::IndexPreTransform&>(index), part);
        break;
      case IndexKind::kOther:
        break;  // refused by CheckKind before
    }
  }

 private:
  // The index's quantizer (PQ, SQ or none) checked, then its code size against the one the
  // quantizer gives (none: d floats).
  void QuantizerAndCodeSize(const faiss::Index& index, size_t code_size,
                            const std::string& part) const {
    size_t expected = index.d * sizeof(float);
    if (const faiss::ProductQuantizer* pq = PqOf(index)) {
      Pq(*pq, index.d, part + "'s product quantizer");
      expected = pq->code_size;
    } else if (const faiss::ScalarQuantizer* sq = SqOf(index)) {
      Sq(*sq, index.d, part + "'s scalar quantizer");
      expected = sq->code_size;
    }
    Require(code_size == expected, part,
            fmt::format("has codes of {} bytes where its kind has {}", code_size, expected));
  }

  // Codes stored one after the other: Flat (the floats), PQ, SQ.
  void Codes(const faiss::IndexFlatCodes& index, const std::string& part) const {
    QuantizerAndCodeSize(index, index.code_size, part);
    Require(index.code_size > 0 && index.codes.size() % index.code_size == 0 &&
                index.codes.size() / index.code_size == static_cast<size_t>(index.ntotal),
            part,
            fmt::format("holds {} bytes of codes for {} vectors of {} bytes", index.codes.size(),
                        index.ntotal, index.code_size));
  }

  void Pq(const faiss::ProductQuantizer& pq, int64_t d, const std::string& part) const {
    Require(static_cast<int64_t>(pq.d) == d, part,
            fmt::format("has dimension {}, its index {}", pq.d, d));
    Require(pq.M >= 1 && pq.d % pq.M == 0 && pq.dsub == pq.d / pq.M, part,
            fmt::format("splits {} dimensions into {} parts of {}", pq.d, pq.M, pq.dsub));
    Require(pq.nbits >= 1 && pq.nbits <= kMaxPqBits && pq.ksub == size_t{1} << pq.nbits, part,
            fmt::format("has {} bits and {} centroids per part", pq.nbits, pq.ksub));
    Require(
        pq.code_size == (pq.nbits * pq.M + 7) / 8, part,
        fmt::format("has codes of {} bytes for {} parts of {} bits", pq.code_size, pq.M, pq.nbits));
    Require(pq.centroids.size() == pq.d * pq.ksub, part,
            fmt::format("holds {} centroid values where {} x {} are needed", pq.centroids.size(),
                        pq.d, pq.ksub));
    Require(pq.transposed_centroids.empty() && pq.centroids_sq_lengths.empty(), part,
            "holds tables FAISS does not write");
  }

  void Sq(const faiss::ScalarQuantizer& sq, int64_t d, const std::string& part) const {
    using SQ = faiss::ScalarQuantizer;
    Require(static_cast<int64_t>(sq.d) == d, part,
            fmt::format("has dimension {}, its index {}", sq.d, d));
    size_t ranges = 0;  // trained values: per dimension (2 d), shared (2) or none
    switch (sq.qtype) {
      case SQ::QT_8bit:
      case SQ::QT_4bit:
      case SQ::QT_6bit:
        ranges = 2 * sq.d;
        break;
      case SQ::QT_8bit_uniform:
      case SQ::QT_4bit_uniform:
        ranges = 2;
        break;
      case SQ::QT_fp16:
      case SQ::QT_8bit_direct:
        break;
      default:
        Require(false, part, fmt::format("has the unknown type {}", static_cast<int>(sq.qtype)));
    }
    const SQ reference(sq.d, sq.qtype);
    Require(sq.code_size == reference.code_size && sq.bits == reference.bits, part,
            fmt::format("has codes of {} bytes ({} bits) where its type has {} ({})", sq.code_size,
                        sq.bits, reference.code_size, reference.bits));
    Require(
        sq.trained.size() == ranges, part,
        fmt::format("holds {} trained values where its type has {}", sq.trained.size(), ranges));
  }

  void Ivf(const faiss::IndexIVF& ivf, const std::string& part) const {
    const faiss::Index& quantizer = *ivf.quantizer;
    const std::string quantizer_part = part + "'s coarse quantizer";
    Index(quantizer, quantizer_part);
    Require(quantizer.d == ivf.d, quantizer_part,
            fmt::format("has dimension {}, its index {}", quantizer.d, ivf.d));
    Require(ivf.nlist >= 1 && quantizer.ntotal == static_cast<int64_t>(ivf.nlist), quantizer_part,
            fmt::format("holds {} centroids for {} lists", quantizer.ntotal, ivf.nlist));
    Require(ivf.direct_map.type == faiss::DirectMap::NoMap, part,
            "has a direct map, which vprfilter never builds");
    QuantizerAndCodeSize(ivf, ivf.code_size, part);
    const auto& lists = static_cast<const faiss::ArrayInvertedLists&>(*ivf.invlists);
    Require(lists.nlist == ivf.nlist && lists.ids.size() == ivf.nlist &&
                lists.codes.size() == ivf.nlist && lists.code_size == ivf.code_size,
            part + "'s inverted lists",
            fmt::format("are {} of codes of {} bytes for {} lists of {}", lists.nlist,
                        lists.code_size, ivf.nlist, ivf.code_size));
    int64_t total = 0;
    for (size_t l = 0; l < ivf.nlist; ++l) {
      const std::vector<faiss::Index::idx_t>& ids = lists.ids[l];
      Require(lists.codes[l].size() == ids.size() * ivf.code_size, part,
              fmt::format("list {} holds {} ids and {} bytes of codes", l, ids.size(),
                          lists.codes[l].size()));
      for (const faiss::Index::idx_t id : ids) {
        Require(id >= 0 && id < ivf.ntotal, part,
                fmt::format("list {} holds reference id {}, outside [0, {})", l, id, ivf.ntotal));
      }
      total += static_cast<int64_t>(ids.size());
    }
    Require(total == ivf.ntotal, part,
            fmt::format("lists hold {} ids for {} vectors", total, ivf.ntotal));
  }

  // The graph FAISS walks: node i's neighbours at level l are
  // neighbors[offsets[i] + cum[l], offsets[i] + cum[l + 1]), for l below levels[i].
  void Hnsw(const faiss::IndexHNSW& index, const std::string& part) const {
    const std::string storage_part = part + "'s storage";
    Index(*index.storage, storage_part);
    Require(index.storage->d == index.d && index.storage->ntotal == index.ntotal, storage_part,
            fmt::format("holds {} vectors of dimension {} for {} of {}", index.storage->ntotal,
                        index.storage->d, index.ntotal, index.d));
    const faiss::HNSW& g = index.hnsw;
    const int64_t n = index.ntotal;
    const std::string graph = part + "'s graph";
    Require(n <= std::numeric_limits<faiss::HNSW::storage_idx_t>::max(), graph,
            fmt::format("has {} nodes, beyond its 32-bit ids", n));
    const std::vector<int>& cum = g.cum_nneighbor_per_level;
    Require(cum.size() >= 2 && cum[0] == 0, graph, "has no neighbour table per level");
    for (size_t l = 1; l < cum.size(); ++l) {
      Require(cum[l] >= cum[l - 1], graph, "has a decreasing neighbour table");
    }
    const int levels_in_table = static_cast<int>(cum.size()) - 1;
    Require(g.assign_probas.size() <= static_cast<size_t>(levels_in_table), graph,
            fmt::format("draws among {} levels but has neighbours for {}", g.assign_probas.size(),
                        levels_in_table));
    Require(g.levels.size() == static_cast<size_t>(n) && g.offsets.size() == g.levels.size() + 1 &&
                g.offsets[0] == 0,
            graph,
            fmt::format("has {} levels and {} offsets for {} nodes", g.levels.size(),
                        g.offsets.size(), n));
    for (int64_t i = 0; i < n; ++i) {
      const int level = g.levels[i];
      Require(level >= 1 && level <= levels_in_table, graph,
              fmt::format("gives node {} the level {}", i, level));
      Require(g.offsets[i + 1] >= g.offsets[i] &&
                  g.offsets[i + 1] - g.offsets[i] == static_cast<size_t>(cum[level]),
              graph, fmt::format("gives node {} room for the wrong number of neighbours", i));
    }
    Require(g.neighbors.size() == g.offsets[n], graph,
            fmt::format("holds {} neighbours where its offsets need {}", g.neighbors.size(),
                        g.offsets[n]));
    for (int64_t i = 0; i < n; ++i) {
      for (int l = 0; l < g.levels[i]; ++l) {
        for (size_t at = g.offsets[i] + cum[l]; at < g.offsets[i] + cum[l + 1]; ++at) {
          const int64_t j = g.neighbors[at];
          // -1 ends a list; a neighbour at level l must itself reach level l.
          Require(j == -1 || (j >= 0 && j < n && g.levels[j] > l), graph,
                  fmt::format("gives node {} the neighbour {} at level {}", i, j, l));
        }
      }
    }
    if (n == 0) {
      Require(g.entry_point == -1 && g.max_level == -1, graph, "of no nodes has an entry point");
    } else {
      Require(g.entry_point >= 0 && g.entry_point < n && g.max_level == g.levels[g.entry_point] - 1,
              graph, fmt::format("enters at node {} on level {}", g.entry_point, g.max_level));
    }
  }

  void PreTransform(const faiss::IndexPreTransform& pre, const std::string& part) const {
    int64_t d = pre.d;
    for (size_t i = 0; i < pre.chain.size(); ++i) {
      const faiss::VectorTransform& t = *pre.chain[i];
      const std::string step = fmt::format("{}'s transform {}", part, i);
      Require(t.is_trained, step, "is not trained");
      Require(t.d_in == d && t.d_out >= 1, step,
              fmt::format("maps {} to {} dimensions after {}", t.d_in, t.d_out, d));
      if (const auto* linear = dynamic_cast<const faiss::LinearTransform*>(&t)) {
        Require(
            linear->A.size() == static_cast<size_t>(t.d_in) * t.d_out, step,
            fmt::format("holds a {}-value matrix for {} x {}", linear->A.size(), t.d_out, t.d_in));
        Require(!linear->have_bias || linear->b.size() == static_cast<size_t>(t.d_out), step,
                fmt::format("holds {} bias values for {} outputs", linear->b.size(), t.d_out));
      } else if (const auto* centring = dynamic_cast<const faiss::CenteringTransform*>(&t)) {
        Require(t.d_out == t.d_in && centring->mean.size() == static_cast<size_t>(t.d_in), step,
                fmt::format("holds a mean of {} values for {}", centring->mean.size(), t.d_in));
      } else if (const auto* remap = dynamic_cast<const faiss::RemapDimensionsTransform*>(&t)) {
        Require(remap->map.size() == static_cast<size_t>(t.d_out), step,
                fmt::format("maps {} of its {} outputs", remap->map.size(), t.d_out));
        for (const int source : remap->map) {
          Require(source >= -1 && source < t.d_in, step,
                  fmt::format("takes input dimension {} of {}", source, t.d_in));
        }
      } else {  // NormalizationTransform
        Require(t.d_out == t.d_in, step, "changes the dimension while normalising");
      }
      d = t.d_out;
    }
    Require(pre.index->d == d, part,
            fmt::format("gives {} dimensions to an index of {}", d, pre.index->d));
    Require(pre.index->ntotal == pre.ntotal, part,
            fmt::format("holds {} vectors, its index {}", pre.ntotal, pre.index->ntotal));
    Index(*pre.index, part + " (after its transforms)");
  }

  std::string what_;
};

}  // namespace

void CheckIndexKind(const faiss::Index& index, const std::string& what) {
  CheckKind(index, what, "the index");
}

void CheckLoadedIndex(const faiss::Index& index, const std::string& what) {
  CheckIndexKind(index, what);
  Checker(what).Index(index, "the index");
}

void PrepareLoadedIndex(faiss::Index& index) {
  faiss::Index* core = &index;
  while (auto* pre = dynamic_cast<faiss::IndexPreTransform*>(core)) core = pre->index;
  if (auto* ivfpq = dynamic_cast<faiss::IndexIVFPQ*>(core); ivfpq && ivfpq->by_residual) {
    ivfpq->precompute_table();
  }
}

}  // namespace vprfilter::internal
