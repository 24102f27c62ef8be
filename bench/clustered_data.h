#pragma once

// The clustered synthetic map of the index benchmarks (docs/benchmarks.md, "index_bench"):
// `centres` Gaussian centres (N(0, 1/D) values, norm ~1), each reference a uniformly drawn centre
// plus N(0, 0.6^2/D) noise; each query a uniformly drawn reference plus N(0, 0.2^2/D) noise.

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "vprfilter/core/tensor.h"

namespace vprfilter::bench {

inline Tensor ClusteredReferences(int64_t n, int64_t d, int64_t centres, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  const float scale = 1.0f / std::sqrt(static_cast<float>(d));
  std::vector<float> c(centres * d);
  for (float& v : c) v = g(rng) * scale;
  std::uniform_int_distribution<int64_t> pick(0, centres - 1);
  Tensor t({n, d});
  for (int64_t i = 0; i < n; ++i) {
    const float* centre = c.data() + pick(rng) * d;
    for (int64_t j = 0; j < d; ++j) t.data()[i * d + j] = centre[j] + 0.6f * scale * g(rng);
  }
  return t;
}

inline Tensor NearQueries(const Tensor& references, int64_t nq, uint64_t seed) {
  const int64_t d = references.dim(1);
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  const float scale = 0.2f / std::sqrt(static_cast<float>(d));
  std::uniform_int_distribution<int64_t> pick(0, references.dim(0) - 1);
  Tensor q({nq, d});
  for (int64_t i = 0; i < nq; ++i) {
    const float* r = references.data() + pick(rng) * d;
    for (int64_t j = 0; j < d; ++j) q.data()[i * d + j] = r[j] + scale * g(rng);
  }
  return q;
}

}  // namespace vprfilter::bench
