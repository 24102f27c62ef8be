// Approximate place indexes at scale (issue 10): exact BlockedTopMatches against FAISS indexes
// behind IndexedTopMatches on clustered synthetic data (clustered_data.h; seeds 1 and 2). Every
// method returns top 10 with the quality window 10 (k' = 22 candidates). Prints per index and
// setting: build seconds (train + add), index bytes (serialised), queries/s, recall@1 and recall@10
// against exact, for the re-ranked result and for the index's own ranking, and the quality's mean
// relative error against exact's (queries with exact's best match). Usage: index_bench [R [Q [D
// [centres [train [factory:param,param;...]]]]]]
//   default 1000000 1000 256 10000 160000 "IVF4096,PQ32:16,32,64,128;HNSW32:64,128,256"
//   (the parameter list is nprobe for IVF, ef_search for HNSW).

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "bench_util.h"
#include "clustered_data.h"
#include "vprfilter/matching/place_index.h"
#include "vprfilter/matching/top_matches.h"

namespace {

using vprfilter::bench::Clock;
using vprfilter::bench::PeakRssMiB;
using vprfilter::bench::Seconds;

// recall@1: same best as exact; recall@10: share of exact's top 10 in the method's top 10.
struct Recall {
  double at1 = 0, at10 = 0;
};

// The quality's mean relative error against exact's, over the queries with exact's best match
// (where the two qualities measure the same match).
double QualityError(const vprfilter::TopMatchResult& found,
                    const vprfilter::TopMatchResult& exact) {
  double sum = 0;
  int64_t count = 0;
  for (size_t q = 0; q < exact.matches.size(); ++q) {
    const vprfilter::QueryMatch &f = found.matches[q], &e = exact.matches[q];
    if (f.best != e.best || e.quality == 0) continue;
    sum += std::abs(f.quality - e.quality) / std::abs(e.quality);
    ++count;
  }
  return count > 0 ? sum / count : 0;
}

Recall Compare(const std::vector<std::vector<int64_t>>& tops,
               const vprfilter::TopMatchResult& exact) {
  Recall r;
  const size_t nq = exact.matches.size();
  for (size_t q = 0; q < nq; ++q) {
    const std::vector<int64_t>& e = exact.matches[q].top;
    r.at1 += !tops[q].empty() && tops[q][0] == e[0];
    const std::set<int64_t> truth(e.begin(), e.end());
    int64_t hits = 0;
    for (size_t i = 0; i < std::min<size_t>(10, tops[q].size()); ++i)
      hits += truth.count(tops[q][i]);
    r.at10 += hits / 10.0;
  }
  r.at1 /= nq;
  r.at10 /= nq;
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  const int64_t r = argc > 1 ? std::atoll(argv[1]) : 1000000;
  const int64_t nq = argc > 2 ? std::atoll(argv[2]) : 1000;
  const int64_t d = argc > 3 ? std::atoll(argv[3]) : 256;
  const int64_t centres = argc > 4 ? std::atoll(argv[4]) : 10000;
  const int64_t train = argc > 5 ? std::atoll(argv[5]) : 160000;
  const std::string plan = argc > 6 ? argv[6] : "IVF4096,PQ32:16,32,64,128;HNSW32:64,128,256";
  std::printf("references %lld x D %lld in %lld clusters, %lld queries, train %lld; load %.2f\n",
              static_cast<long long>(r), static_cast<long long>(d), static_cast<long long>(centres),
              static_cast<long long>(nq), static_cast<long long>(train),
              vprfilter::bench::LoadAverage());
  const vprfilter::Tensor references = vprfilter::bench::ClusteredReferences(r, d, centres, 1);
  const vprfilter::Tensor queries = vprfilter::bench::NearQueries(references, nq, 2);
  const vprfilter::ReferenceNorms norms = vprfilter::ComputeReferenceNorms(references);
  vprfilter::TopMatchOptions options;
  options.k = 10;
  options.window = 10;
  const int64_t keep = std::max(options.k, 2 * options.window + 2);
  auto start = Clock::now();
  const vprfilter::TopMatchResult exact =
      vprfilter::BlockedTopMatches(queries, references, norms, options);
  const double exact_s = Seconds(start);
  const double exact_qps = nq / exact_s;
  const double exact_bytes = static_cast<double>(r) * d * sizeof(float);
  std::printf("%-16s %7s %9s %11s %6s %9s %6s %7s %7s %7s %7s %7s  load\n", "index", "param",
              "build s", "bytes", "mem %", "queries/s", "x", "R@1", "R@10", "idx R@1", "idx R@10",
              "qual e");
  std::printf("%-16s %7s %9s %11.0f %6.1f %9.1f %6.1f %7.3f %7.3f %7s %7s %7s  %.2f\n", "exact",
              "-", "-", exact_bytes, 100.0, exact_qps, 1.0, 1.0, 1.0, "-", "-", "-",
              vprfilter::bench::LoadAverage());
  std::stringstream list(plan);
  for (std::string item; std::getline(list, item, ';');) {
    const size_t colon = item.rfind(':');
    vprfilter::PlaceIndexOptions build;
    build.factory = item.substr(0, colon);
    build.train_size = train;
    start = Clock::now();
    const vprfilter::PlaceIndex index = vprfilter::PlaceIndex::Build(references, build);
    const double build_s = Seconds(start);
    const double bytes = static_cast<double>(index.MemoryBytes());
    const bool hnsw = build.factory.find("HNSW") == 0;
    std::stringstream params(item.substr(colon + 1));
    for (std::string p; std::getline(params, p, ',');) {
      vprfilter::IndexSearchOptions search;
      (hnsw ? search.ef_search : search.nprobe) = std::atoll(p.c_str());
      start = Clock::now();
      const vprfilter::TopMatchResult found =
          vprfilter::IndexedTopMatches(index, queries, references, norms, options, search);
      const double qps = nq / Seconds(start);
      std::vector<std::vector<int64_t>> tops(nq), own(nq);
      for (int64_t q = 0; q < nq; ++q) tops[q] = found.matches[q].top;
      const vprfilter::PlaceIndex::Candidates c = index.Search(queries.data(), nq, keep, search);
      for (int64_t q = 0; q < nq; ++q)
        own[q].assign(c.nearest.begin() + q * keep, c.nearest.begin() + q * keep + 10);
      const Recall reranked = Compare(tops, exact), alone = Compare(own, exact);
      std::printf("%-16s %7s %9.1f %11.0f %6.1f %9.1f %6.1f %7.3f %7.3f %7.3f %7.3f %7.4f  %.2f\n",
                  build.factory.c_str(), ((hnsw ? "ef=" : "np=") + p).c_str(), build_s, bytes,
                  100.0 * bytes / exact_bytes, qps, qps / exact_qps, reranked.at1, reranked.at10,
                  alone.at1, alone.at10, QualityError(found, exact),
                  vprfilter::bench::LoadAverage());
      std::fflush(stdout);
    }
  }
  std::printf("exact: %.2f s for %lld queries; peak RSS %.0f MiB\n", exact_s,
              static_cast<long long>(nq), PeakRssMiB());
  return 0;
}
