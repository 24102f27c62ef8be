#include "vprfilter/matching/place_index.h"

#include <dnnl.h>
#include <faiss/IndexFlat.h>
#include <faiss/IndexHNSW.h>
#include <faiss/IndexIVF.h>
#include <faiss/IndexIVFPQ.h>
#include <faiss/IndexPQ.h>
#include <faiss/IndexPreTransform.h>
#include <faiss/VectorTransform.h>
#include <faiss/impl/FaissException.h>
#include <faiss/impl/io.h>
#include <faiss/index_factory.h>
#include <faiss/index_io.h>
#include <faiss/utils/distances.h>

#include <algorithm>
#include <memory>
#include <new>
#include <numeric>
#include <random>

#include "matching/faiss_index_check.h"
#include "vprfilter/core/error.h"

namespace vprfilter {

void PlaceIndexOptions::Check() const {
  if (train_size < 1) {
    throw Error("PlaceIndexOptions::train_size must be >= 1, got " + std::to_string(train_size));
  }
  if (pca_dim < 0) {
    throw Error("PlaceIndexOptions::pca_dim must be >= 0, got " + std::to_string(pca_dim));
  }
}

void IndexSearchOptions::Check() const {
  if (nprobe < 1) {
    throw Error("IndexSearchOptions::nprobe must be >= 1, got " + std::to_string(nprobe));
  }
  if (ef_search < 1) {
    throw Error("IndexSearchOptions::ef_search must be >= 1, got " + std::to_string(ef_search));
  }
  if (far_lists < 1) {
    throw Error("IndexSearchOptions::far_lists must be >= 1, got " + std::to_string(far_lists));
  }
}

struct PlaceIndex::Impl {
  std::unique_ptr<faiss::Index> index;
  // IVF indexes: the coarse centroids c as rows [-2 c, |c|^2] (nlist x (d' + 1)), so the largest
  // inner product with [q', 1] is the centroid farthest from the query q' in the index's space.
  std::vector<float> far_centroids;

  void PrepareFarthest();
  void SearchIvf(const std::vector<float>& queries, int64_t num_queries, int64_t k,
                 const IndexSearchOptions& options, Candidates& out) const;
};

namespace {

// Rows are added (and normalised) this many at a time, so a copy of the whole map is never made.
constexpr int64_t kAddChunk = 16384;

std::vector<float> Normalised(const float* rows, int64_t count, int64_t dim) {
  std::vector<float> out(rows, rows + count * dim);
  faiss::fvec_renorm_L2(dim, count, out.data());
  return out;
}

// The index under the transforms (PCA, OPQ) where the search parameters apply.
const faiss::Index* Core(const faiss::Index* index) {
  while (const auto* pre = dynamic_cast<const faiss::IndexPreTransform*>(index)) {
    index = pre->index;
  }
  return index;
}

// Counts the bytes write_index produces without keeping them.
struct CountingWriter : faiss::IOWriter {
  size_t bytes = 0;
  size_t operator()(const void*, size_t size, size_t nitems) override {
    bytes += size * nitems;
    return nitems;
  }
};

// FAISS's k-means prints a warning for fewer than 39 training points per centroid; we state the
// sample size instead (docs/index.md), and the library prints nothing. OPQ trains a product
// quantizer of its own unless it is given one: `opq_quantizers` keeps those alive for training.
void QuietenTraining(faiss::Index* index,
                     std::vector<std::unique_ptr<faiss::ProductQuantizer>>& opq_quantizers) {
  if (auto* pre = dynamic_cast<faiss::IndexPreTransform*>(index)) {
    for (faiss::VectorTransform* transform : pre->chain) {
      if (auto* opq = dynamic_cast<faiss::OPQMatrix*>(transform); opq && opq->pq == nullptr) {
        opq_quantizers.push_back(std::make_unique<faiss::ProductQuantizer>(opq->d_out, opq->M, 8));
        opq_quantizers.back()->cp.min_points_per_centroid = 1;
        opq->pq = opq_quantizers.back().get();
      }
    }
    QuietenTraining(pre->index, opq_quantizers);
  } else if (auto* ivf = dynamic_cast<faiss::IndexIVF*>(index)) {
    ivf->cp.min_points_per_centroid = 1;
    if (auto* ivfpq = dynamic_cast<faiss::IndexIVFPQ*>(ivf)) {
      ivfpq->pq.cp.min_points_per_centroid = 1;
      // Polysemous codes only serve Hamming pre-filtering, which we do not use; their training
      // (simulated annealing) costs minutes.
      ivfpq->do_polysemous_training = false;
    }
  } else if (auto* pq = dynamic_cast<faiss::IndexPQ*>(index)) {
    pq->pq.cp.min_points_per_centroid = 1;
    pq->do_polysemous_training = false;
  } else if (auto* hnsw = dynamic_cast<faiss::IndexHNSW*>(index)) {
    QuietenTraining(hnsw->storage, opq_quantizers);
  }
}

// After training: the index must not point at QuietenTraining's quantizers.
void ForgetOpqQuantizers(faiss::Index* index) {
  if (auto* pre = dynamic_cast<faiss::IndexPreTransform*>(index)) {
    for (faiss::VectorTransform* transform : pre->chain) {
      if (auto* opq = dynamic_cast<faiss::OPQMatrix*>(transform)) opq->pq = nullptr;
    }
  }
}

// Lists ranked by their centroids' distance beyond far_lists, so empty ones can be skipped.
constexpr int64_t kSpareFarLists = 8;
// Centroid scores held at once (queries x nlist floats, 16 MiB: 1,024 queries at IVF4096).
constexpr int64_t kCoarseScores = int64_t{1} << 22;

}  // namespace

void PlaceIndex::Impl::PrepareFarthest() {
  far_centroids.clear();
  const auto* ivf = dynamic_cast<const faiss::IndexIVF*>(Core(index.get()));
  if (ivf == nullptr || !ivf->is_trained) return;
  const int64_t nlist = static_cast<int64_t>(ivf->nlist), d = ivf->d;
  std::vector<float> centroids(nlist * d);
  ivf->quantizer->reconstruct_n(0, nlist, centroids.data());
  far_centroids.resize(nlist * (d + 1));
  for (int64_t l = 0; l < nlist; ++l) {
    const float* c = centroids.data() + l * d;
    float* row = far_centroids.data() + l * (d + 1);
    double norm2 = 0;
    for (int64_t j = 0; j < d; ++j)
      row[j] = -2.0f * c[j], norm2 += static_cast<double>(c[j]) * c[j];
    row[d] = static_cast<float>(norm2);
  }
}

PlaceIndex::PlaceIndex() : impl_(std::make_unique<Impl>()) {}
PlaceIndex::~PlaceIndex() = default;
PlaceIndex::PlaceIndex(PlaceIndex&&) noexcept = default;
PlaceIndex& PlaceIndex::operator=(PlaceIndex&&) noexcept = default;

int64_t PlaceIndex::size() const { return impl_->index ? impl_->index->ntotal : 0; }
int64_t PlaceIndex::dim() const { return impl_->index ? impl_->index->d : 0; }

PlaceIndex PlaceIndex::Build(const Tensor& references, const PlaceIndexOptions& options) {
  if (references.rank() != 2 || references.dim(0) < 1) {
    throw Error("PlaceIndex: expected R x D references with R >= 1, got " +
                ShapeToString(references.shape()));
  }
  return Build(ReferenceRows(references), options);
}

PlaceIndex PlaceIndex::Build(const ReferenceRows& references, const PlaceIndexOptions& options) {
  options.Check();
  if (references.rows() < 1) throw Error("PlaceIndex: expected at least one reference, got 0");
  const int64_t n = references.rows(), dim = references.dim();
  const std::string& factory = options.factory;
  const std::string field = "PlaceIndexOptions::factory \"" + factory + "\"";
  if (factory.empty()) throw Error(field + ": empty (no index: search exactly)");
  if (options.pca_dim >= dim) {
    throw Error("PlaceIndexOptions::pca_dim must be below the descriptor length " +
                std::to_string(dim) + ", got " + std::to_string(options.pca_dim));
  }
  const std::string full =
      options.pca_dim > 0 ? "PCA" + std::to_string(options.pca_dim) + "," + factory : factory;
  PlaceIndex result;
  try {
    result.impl_->index.reset(
        faiss::index_factory(static_cast<int>(dim), full.c_str(), faiss::METRIC_L2));
  } catch (const faiss::FaissException& e) {
    throw Error(field + " is not a FAISS index factory string FAISS can build for " +
                std::to_string(dim) + "-long descriptors: " + e.msg);
  }
  faiss::Index* index = result.impl_->index.get();
  // Only kinds a database file can be read back with (faiss_index_check.h).
  internal::CheckIndexKind(*index, field);
  if (dynamic_cast<const faiss::IndexFlat*>(Core(index)) != nullptr && options.pca_dim == 0 &&
      dynamic_cast<const faiss::IndexPreTransform*>(index) == nullptr) {
    throw Error(field +
                " is the exact search, which the database does without an index: leave "
                "the factory empty");
  }
  const int64_t train = std::min(options.train_size, n);
  std::vector<int64_t> rows(n);
  std::iota(rows.begin(), rows.end(), 0);
  if (train < n) {
    std::mt19937_64 rng(options.seed);
    std::shuffle(rows.begin(), rows.end(), rng);
    rows.resize(train);
    std::sort(rows.begin(), rows.end());  // the sample in map order: deterministic, cache-friendly
  }
  try {
    if (!index->is_trained) {
      std::vector<std::unique_ptr<faiss::ProductQuantizer>> opq_quantizers;
      QuietenTraining(index, opq_quantizers);
      std::vector<float> sample(train * dim);
      for (int64_t i = 0; i < train; ++i) {
        std::copy_n(references.Row(rows[i]), dim, sample.data() + i * dim);
      }
      faiss::fvec_renorm_L2(dim, train, sample.data());
      index->train(train, sample.data());
      ForgetOpqQuantizers(index);
    }
  } catch (const faiss::FaissException& e) {
    throw Error(field + ": FAISS could not train it on " + std::to_string(train) +
                " references (PlaceIndexOptions::train_size): " + e.msg);
  }
  result.info_ = {{"factory", factory},  {"pca_dim", options.pca_dim},
                  {"train_size", train}, {"seed", options.seed},
                  {"dim", dim},          {"metric", "L2 on L2-normalised descriptors"}};
  result.impl_->PrepareFarthest();
  for (const auto& [rows_of_segment, count] : references.segments()) {
    result.Add(rows_of_segment, count);
  }
  return result;
}

void PlaceIndex::Add(const float* references, int64_t count) {
  if (!impl_->index) throw Error("PlaceIndex::Add: the index is empty (default-made)");
  const int64_t dim = impl_->index->d;
  try {
    for (int64_t start = 0; start < count; start += kAddChunk) {
      const int64_t rows = std::min(kAddChunk, count - start);
      const std::vector<float> chunk = Normalised(references + start * dim, rows, dim);
      impl_->index->add(rows, chunk.data());
    }
  } catch (const faiss::FaissException& e) {
    throw Error("PlaceIndex::Add: FAISS failed: " + e.msg);
  }
  info_["num_references"] = impl_->index->ntotal;
}

PlaceIndex::Candidates PlaceIndex::Search(const float* queries, int64_t num_queries, int64_t k,
                                          const IndexSearchOptions& options) const {
  options.Check();
  if (!impl_->index) throw Error("PlaceIndex::Search: the index is empty (default-made)");
  if (k < 1) throw Error("PlaceIndex::Search: k must be >= 1, got " + std::to_string(k));
  const faiss::Index* index = impl_->index.get();
  const int64_t dim = index->d;
  // Per-call parameters (never the index's own fields), so concurrent searches do not interfere.
  // IVF indexes take theirs in SearchIvf.
  faiss::SearchParametersHNSW hnsw;
  hnsw.efSearch = static_cast<int>(options.ef_search);
  faiss::SearchParameters* core = nullptr;
  if (dynamic_cast<const faiss::IndexHNSW*>(Core(index)) != nullptr) core = &hnsw;
  faiss::SearchParametersPreTransform pre;
  pre.index_params = core;
  faiss::SearchParameters* params = index == Core(index) ? core : &pre;

  Candidates out;
  out.nearest.resize(num_queries * k);
  out.far_begin.assign(num_queries + 1, 0);
  if (num_queries == 0) return out;
  const std::vector<float> q = Normalised(queries, num_queries, dim);
  try {
    if (!impl_->far_centroids.empty()) {
      impl_->SearchIvf(q, num_queries, k, options, out);
    } else {
      std::vector<float> distances(num_queries * k);
      index->search(num_queries, q.data(), k, distances.data(), out.nearest.data(), params);
      std::vector<float> negated(q.size());
      for (size_t i = 0; i < q.size(); ++i) negated[i] = -q[i];
      out.far.resize(num_queries);
      index->search(num_queries, negated.data(), 1, distances.data(), out.far.data(), params);
      for (int64_t i = 0; i < num_queries; ++i) out.far_begin[i + 1] = out.far_begin[i] + 1;
    }
  } catch (const faiss::FaissException& e) {
    throw Error("PlaceIndex::Search: FAISS failed: " + e.msg);
  }
  // The ids address the references directly (the exact re-ranking): a loaded index is checked
  // for this, and an id out of range is never used.
  const int64_t n = index->ntotal;
  for (const std::vector<int64_t>* ids : {&out.nearest, &out.far}) {
    for (const int64_t id : *ids) {
      if (id < -1 || id >= n) {
        throw Error("PlaceIndex::Search: FAISS returned reference id " + std::to_string(id) +
                    ", outside [0, " + std::to_string(n) + "): the index is corrupt");
      }
    }
  }
  return out;
}

// IVF indexes: one product of the queries with the centroids gives both the lists to probe (the
// nearest nprobe) and the far lists, whose members are the far candidates; the index then scans
// the probed lists (search_preassigned), so the centroids are not compared twice.
void PlaceIndex::Impl::SearchIvf(const std::vector<float>& queries, int64_t num_queries, int64_t k,
                                 const IndexSearchOptions& options, Candidates& out) const {
  const faiss::Index* top = index.get();
  const auto* ivf = dynamic_cast<const faiss::IndexIVF*>(Core(top));
  const int64_t d = ivf->d, nlist = static_cast<int64_t>(ivf->nlist);
  const int64_t nprobe = std::min(options.nprobe, nlist);
  const int64_t far = std::min(options.far_lists, nlist);
  const int64_t ranked = std::min(far + kSpareFarLists, nlist);
  faiss::SearchParametersIVF params;
  params.nprobe = static_cast<size_t>(nprobe);
  const float* core = queries.data();
  std::unique_ptr<const float[]> transformed;
  if (const auto* chain = dynamic_cast<const faiss::IndexPreTransform*>(top)) {
    core = chain->apply_chain(num_queries, queries.data());
    if (core != queries.data()) transformed.reset(core);
  }
  const int64_t chunk = std::clamp<int64_t>(kCoarseScores / nlist, 1, num_queries);
  std::vector<float> augmented(chunk * (d + 1)), scores(chunk * nlist);
  std::vector<int64_t> assign(chunk * nprobe), far_list_ids(chunk * far, -1);
  std::vector<float> coarse(chunk * nprobe), distances(chunk * k);
  for (int64_t start = 0; start < num_queries; start += chunk) {
    const int64_t rows = std::min(chunk, num_queries - start);
    for (int64_t i = 0; i < rows; ++i) {
      std::copy_n(core + (start + i) * d, d, augmented.data() + i * (d + 1));
      augmented[i * (d + 1) + d] = 1.0f;
    }
    // scores[i][l] = |c_l|^2 - 2 q_i.c_l = |q_i - c_l|^2 - |q_i|^2
    if (dnnl_sgemm('N', 'T', rows, nlist, d + 1, 1.0f, augmented.data(), d + 1,
                   far_centroids.data(), d + 1, 0.0f, scores.data(), nlist) != dnnl_success) {
      throw Error("PlaceIndex::Search: the product with the IVF centroids failed");
    }
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < rows; ++i) {
      const float* row = scores.data() + i * nlist;
      const float* x = core + (start + i) * d;
      double norm2 = 0;
      for (int64_t j = 0; j < d; ++j) norm2 += static_cast<double>(x[j]) * x[j];
      std::vector<std::pair<float, int64_t>> lists(nlist);
      for (int64_t l = 0; l < nlist; ++l) lists[l] = {row[l], l};
      std::partial_sort(lists.begin(), lists.begin() + nprobe, lists.end());
      for (int64_t j = 0; j < nprobe; ++j) {
        assign[i * nprobe + j] = lists[j].second;
        coarse[i * nprobe + j] = lists[j].first + static_cast<float>(norm2);
      }
      // Farthest first; ties to the lower list.
      std::partial_sort(lists.begin(), lists.begin() + ranked, lists.end(),
                        [](const auto& a, const auto& b) {
                          return a.first > b.first || (a.first == b.first && a.second < b.second);
                        });
      int64_t taken = 0;
      for (int64_t j = 0; j < ranked && taken < far; ++j) {
        if (ivf->invlists->list_size(lists[j].second) > 0) {
          far_list_ids[i * far + taken++] = lists[j].second;
        }
      }
      for (; taken < far; ++taken) far_list_ids[i * far + taken] = -1;
    }
    int64_t* nearest = out.nearest.data() + start * k;
    ivf->search_preassigned(rows, core + start * d, k, assign.data(), coarse.data(),
                            distances.data(), nearest, false, &params);
    for (int64_t i = 0; i < rows; ++i) {
      for (int64_t j = 0; j < far; ++j) {
        const int64_t list = far_list_ids[i * far + j];
        if (list < 0) break;
        faiss::InvertedLists::ScopedIds ids(ivf->invlists, list);
        out.far.insert(out.far.end(), ids.get(), ids.get() + ivf->invlists->list_size(list));
      }
      out.far_begin[start + i + 1] = static_cast<int64_t>(out.far.size());
    }
  }
}

std::vector<uint8_t> PlaceIndex::Serialize() const {
  if (!impl_->index) throw Error("PlaceIndex::Serialize: the index is empty (default-made)");
  faiss::VectorIOWriter writer;
  faiss::write_index(impl_->index.get(), &writer);
  return std::move(writer.data);
}

int64_t PlaceIndex::MemoryBytes() const {
  if (!impl_->index) return 0;
  CountingWriter counter;
  faiss::write_index(impl_->index.get(), &counter);
  int64_t bytes = static_cast<int64_t>(counter.bytes);
  // IVF-PQ's precomputed distance tables (nlist x M x 2^nbits floats) are rebuilt on loading, not
  // serialised, but they are memory all the same.
  if (const auto* ivfpq = dynamic_cast<const faiss::IndexIVFPQ*>(Core(impl_->index.get()))) {
    bytes += static_cast<int64_t>(ivfpq->precomputed_table.nbytes());
  }
  return bytes + static_cast<int64_t>(impl_->far_centroids.size() * sizeof(float));
}

PlaceIndex PlaceIndex::Deserialize(std::vector<uint8_t> bytes, const nlohmann::json& info,
                                   const std::string& what) {
  faiss::VectorIOReader reader;
  reader.data = std::move(bytes);
  internal::CheckIndexStream(reader.data, what);
  PlaceIndex result;
  try {
    // The IVF-PQ table is computed from codebooks that are checked first.
    result.impl_->index.reset(faiss::read_index(&reader, faiss::IO_FLAG_SKIP_PRECOMPUTE_TABLE));
  } catch (const faiss::FaissException& e) {
    throw Error(what + ": FAISS cannot read its index: " + e.msg);
  } catch (const std::bad_alloc&) {
    throw Error(what +
                ": FAISS cannot read its index: a length in it asks for more memory than "
                "there is");
  }
  // (FAISS versions after 1.7.3 read "null" as no index.)
  if (!result.impl_->index) throw Error(what + ": its index is FAISS's empty (\"null\") index");
  if (reader.rp != reader.data.size()) {
    throw Error(what + ": its index has " + std::to_string(reader.data.size() - reader.rp) +
                " bytes FAISS did not read");
  }
  internal::CheckLoadedIndex(*result.impl_->index, what);
  internal::PrepareLoadedIndex(*result.impl_->index);
  result.impl_->PrepareFarthest();
  result.info_ = info;
  result.info_["num_references"] = result.impl_->index->ntotal;
  return result;
}

}  // namespace vprfilter
