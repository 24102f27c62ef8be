// Top matches through an approximate index (docs/index.md, "Candidates and quality"): the index
// proposes candidates, their distances are recomputed exactly, so only the candidate set and the
// farthest candidates are approximate.

#include <faiss/utils/distances.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "matching/candidate_quality.h"
#include "vprfilter/core/error.h"
#include "vprfilter/matching/cosine_distance.h"
#include "vprfilter/matching/place_index.h"

namespace vprfilter {
namespace {

using internal::Candidate;

// The same value BlockedTopMatches computes for this pair: 1 - q.r / (|q| |r|) (in float, with the
// same inverse norms; the sum may round differently from sgemm's in the last bits).
float CosineDistance(const float* q, const float* r, int64_t d, float inv_q, float inv_r) {
  double dot = 0;
  for (int64_t i = 0; i < d; ++i) dot += static_cast<double>(q[i]) * r[i];
  return 1.0f - static_cast<float>(dot) * inv_q * inv_r;
}

}  // namespace

TopMatchResult IndexedTopMatches(const PlaceIndex& index, const Tensor& queries,
                                 const Tensor& references, const ReferenceNorms& norms,
                                 const TopMatchOptions& options, const IndexSearchOptions& search) {
  if (references.rank() != 2) {
    throw Error("references must be R x D, got " + ShapeToString(references.shape()));
  }
  return IndexedTopMatches(index, queries, ReferenceRows(references), norms, options, search);
}

TopMatchResult IndexedTopMatches(const PlaceIndex& index, const Tensor& queries,
                                 const ReferenceRows& references, const ReferenceNorms& norms,
                                 const TopMatchOptions& options, const IndexSearchOptions& search) {
  if (queries.rank() != 2 || queries.dim(1) != references.dim()) {
    throw Error(fmt::format(
        "descriptor matrices must be Q x D and R x D with the same D, got {} and {} x {}",
        ShapeToString(queries.shape()), references.rows(), references.dim()));
  }
  if (options.distance != DistanceKind::kCosine) {
    throw Error("an index searches by cosine distance; TopMatchOptions::distance is " +
                std::string(ToString(options.distance)) + " (search those exactly)");
  }
  if (options.keep_distances) {
    throw Error(
        "TopMatchOptions::keep_distances needs every distance: an index gives only "
        "candidates (search exactly)");
  }
  if (options.window < 0) {
    throw Error("TopMatchOptions::window must be >= 0, got " + std::to_string(options.window));
  }
  if (options.k < 0) {
    throw Error("TopMatchOptions::k must be >= 0, got " + std::to_string(options.k));
  }
  const int64_t nq = queries.dim(0), nr = references.rows(), d = queries.dim(1);
  if (nr == 0 && nq > 0) throw Error("matching: there are no references");
  if (index.size() != nr || static_cast<int64_t>(norms.inverse.size()) != nr) {
    throw Error("matching: the index holds " + std::to_string(index.size()) + " references, " +
                std::to_string(norms.inverse.size()) + " norms for " + std::to_string(nr));
  }
  TopMatchResult result;
  const std::vector<float> inv_q = InverseRowNorms(queries, result.zero_norm_count);
  result.zero_norm_count += norms.zero_norm_count;
  const int64_t keep = std::min(nr, std::max(options.k, 2 * options.window + 2));
  result.matches.resize(nq);
  if (nq == 0) return result;
  const PlaceIndex::Candidates found = index.Search(queries.data(), nq, keep, search);
  const size_t top = static_cast<size_t>(std::min(options.k, nr));
  int64_t short_query = -1, short_found = 0;  // a query with fewer than top candidates
#pragma omp parallel for schedule(static)
  for (int64_t q = 0; q < nq; ++q) {
    const float* query = queries.data() + q * d;
    const auto distance = [&](int64_t r) {
      return CosineDistance(query, references.Row(r), d, inv_q[q], norms.inverse[r]);
    };
    std::vector<Candidate> sorted;
    sorted.reserve(keep);
    for (int64_t i = 0; i < keep; ++i) {
      const int64_t r = found.nearest[q * keep + i];
      if (r >= 0) sorted.push_back({distance(r), r});
    }
    std::sort(sorted.begin(), sorted.end());
    sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
    if (sorted.empty() || sorted.size() < top) {
#pragma omp critical(vprfilter_indexed_short)
      if (short_query < 0) short_query = q, short_found = static_cast<int64_t>(sorted.size());
      continue;
    }
    double max_d = sorted.back().first;
    // Hundreds of far candidates per query (an IVF list): SIMD float dot products, enough for
    // the one distance they decide.
    for (int64_t i = found.far_begin[q]; i < found.far_begin[q + 1]; ++i) {
      const int64_t r = found.far[i];
      if (r < 0) continue;
      const float dot = faiss::fvec_inner_product(query, references.Row(r), d);
      max_d = std::max<double>(max_d, 1.0f - dot * inv_q[q] * norms.inverse[r]);
    }
    QueryMatch& m = result.matches[q];
    m.query = q;
    m.best = sorted.front().second;
    m.distance = sorted.front().first;
    m.quality = internal::CandidateQuality(sorted.front().first, max_d, sorted, options.window);
    for (size_t i = 0; i < top; ++i) {
      m.top.push_back(sorted[i].second);
      m.top_distances.push_back(sorted[i].first);
    }
  }
  if (short_query >= 0) {
    throw Error("matching: the index found " + std::to_string(short_found) + " of the " +
                std::to_string(std::max<size_t>(top, 1)) + " references asked for query " +
                std::to_string(short_query) +
                " (raise IndexSearchOptions::nprobe or IndexSearchOptions::ef_search)");
  }
  return result;
}

}  // namespace vprfilter
