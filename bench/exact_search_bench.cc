// The exact-path decision (issue 10, item 1): our BlockedTopMatches (blocked oneDNN sgemm, cosine,
// per-query candidate heaps) against FAISS IndexFlatIP on L2-normalised vectors, in one run on the
// same data. Both return the top 20 plus the quality candidates: k' = max(20, 2 * 10 + 2) = 22
// nearest references per query; the quality also needs the largest distance, which FAISS gets
// from a second search (the nearest reference of the negated query under inner product is the
// farthest one). Debian's libfaiss links the netlib reference BLAS; FAISS is timed with it and with
// its sgemm_ calls routed to oneDNN's sgemm (the shim below), so the two GEMMs are the same.
// Data: uniform [0, 1) values (seed 1 references, seed 2 queries), as matching_bench.
// Usage: exact_search_bench [R [D [Q1,Q2,... [netlib_max_queries]]]]
//        (default 100000 2560 200,2000 200: netlib BLAS only for query counts up to 200).

#include <dlfcn.h>
#include <dnnl.h>
#include <faiss/IndexFlat.h>
#include <faiss/utils/distances.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "bench_util.h"
#include "vprfilter/matching/top_matches.h"

namespace {

using vprfilter::bench::Clock;
using vprfilter::bench::Seconds;

bool g_faiss_uses_onednn = false;

}  // namespace

// FAISS's BLAS entry point (Fortran, column-major). Row-major C^T = B^T A^T is the same memory, so
// the operands swap: the usual way to call a row-major GEMM for a column-major one.
extern "C" int sgemm_(const char* transa, const char* transb, const int* m, const int* n,
                      const int* k, const float* alpha, const float* a, const int* lda,
                      const float* b, const int* ldb, const float* beta, float* c, const int* ldc) {
  if (g_faiss_uses_onednn) {
    return dnnl_sgemm(*transb, *transa, *n, *m, *k, *alpha, b, *ldb, a, *lda, *beta, c, *ldc) ==
                   dnnl_success
               ? 0
               : 1;
  }
  using Sgemm =
      int (*)(const char*, const char*, const int*, const int*, const int*, const float*,
              const float*, const int*, const float*, const int*, const float*, float*, const int*);
  static const Sgemm netlib = reinterpret_cast<Sgemm>(dlsym(RTLD_NEXT, "sgemm_"));
  if (netlib == nullptr) {
    std::fprintf(stderr, "no netlib sgemm_ found\n");
    std::exit(2);
  }
  return netlib(transa, transb, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
}

namespace {

struct FaissRun {
  double top_s = 0, max_s = 0;
  std::vector<int64_t> labels;
};

// What FAISS needs for the same answers: normalised queries, k' nearest, the farthest.
FaissRun SearchFaiss(const faiss::IndexFlatIP& index, const vprfilter::Tensor& queries,
                     int64_t keep) {
  const int64_t nq = queries.dim(0), d = queries.dim(1);
  FaissRun run;
  auto start = Clock::now();
  std::vector<float> q(queries.data(), queries.data() + nq * d);
  faiss::fvec_renorm_L2(d, nq, q.data());
  std::vector<float> similarities(nq * keep);
  run.labels.resize(nq * keep);
  index.search(nq, q.data(), keep, similarities.data(), run.labels.data());
  run.top_s = Seconds(start);
  start = Clock::now();
  for (float& v : q) v = -v;
  std::vector<float> far(nq);
  std::vector<int64_t> far_label(nq);
  index.search(nq, q.data(), 1, far.data(), far_label.data());
  run.max_s = Seconds(start);
  return run;
}

}  // namespace

int main(int argc, char** argv) {
  const int64_t r = argc > 1 ? std::atoll(argv[1]) : 100000;
  const int64_t d = argc > 2 ? std::atoll(argv[2]) : 2560;
  std::vector<int64_t> query_counts;
  {
    std::stringstream list(argc > 3 ? argv[3] : "200,2000");
    for (std::string item; std::getline(list, item, ',');)
      query_counts.push_back(std::atoll(item.c_str()));
  }
  const int64_t netlib_max = argc > 4 ? std::atoll(argv[4]) : 200;
  const int64_t k = 20, window = 10, keep = std::max(k, 2 * window + 2);
  std::printf(
      "references %lld x D %lld, uniform [0,1); top %lld + quality -> k' = %lld; load %.2f\n",
      static_cast<long long>(r), static_cast<long long>(d), static_cast<long long>(k),
      static_cast<long long>(keep), vprfilter::bench::LoadAverage());
  const vprfilter::Tensor references = vprfilter::bench::RandomUniform(r, d, 1);
  const vprfilter::ReferenceNorms norms = vprfilter::ComputeReferenceNorms(references);
  faiss::IndexFlatIP index(d);
  {
    std::vector<float> normalised(references.data(), references.data() + references.size());
    faiss::fvec_renorm_L2(d, r, normalised.data());
    index.add(r, normalised.data());
  }
  std::printf("%8s %-34s %9s %9s %9s %9s\n", "queries", "method", "top k' s", "max s", "total s",
              "queries/s");
  for (const int64_t nq : query_counts) {
    const vprfilter::Tensor queries = vprfilter::bench::RandomUniform(nq, d, 2);
    vprfilter::TopMatchOptions options;
    options.k = k;
    options.window = window;
    auto start = Clock::now();
    const vprfilter::TopMatchResult ours =
        vprfilter::BlockedTopMatches(queries, references, norms, options);
    const double ours_s = Seconds(start);
    std::printf("%8lld %-34s %9.3f %9s %9.3f %9.1f   (load %.2f)\n", static_cast<long long>(nq),
                "ours: BlockedTopMatches (oneDNN)", ours_s, "-", ours_s, nq / ours_s,
                vprfilter::bench::LoadAverage());
    for (const bool onednn : {true, false}) {
      if (!onednn && nq > netlib_max) {
        std::printf("%8lld %-34s   skipped (above %lld queries)\n", static_cast<long long>(nq),
                    "FAISS IndexFlatIP, netlib BLAS", static_cast<long long>(netlib_max));
        continue;
      }
      g_faiss_uses_onednn = onednn;
      const FaissRun run = SearchFaiss(index, queries, keep);
      // Same best match (ties aside, which uniform random data does not produce in practice).
      int64_t same_best = 0;
      for (int64_t q = 0; q < nq; ++q) same_best += run.labels[q * keep] == ours.matches[q].best;
      std::printf("%8lld %-34s %9.3f %9.3f %9.3f %9.1f   (load %.2f, same best %lld/%lld)\n",
                  static_cast<long long>(nq),
                  onednn ? "FAISS IndexFlatIP, oneDNN sgemm" : "FAISS IndexFlatIP, netlib BLAS",
                  run.top_s, run.max_s, run.top_s + run.max_s, nq / (run.top_s + run.max_s),
                  vprfilter::bench::LoadAverage(), static_cast<long long>(same_best),
                  static_cast<long long>(nq));
    }
  }
  return 0;
}
