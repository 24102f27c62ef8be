#pragma once

// Small helpers shared by the matching and index benchmarks (header-only: they link only the
// library, not bench_support's OpenCV dnn).

#include <cstdint>
#include <cstdlib>
#include <random>

#include "vprfilter/core/tensor.h"

namespace vprfilter::bench {

// The 1-minute load average, printed beside timings on this shared machine (-1 if unknown).
inline double LoadAverage() {
  double load[1] = {-1};
  return getloadavg(load, 1) == 1 ? load[0] : -1;
}

// n x d values uniform in [0, 1) from a seeded generator.
inline Tensor RandomUniform(int64_t n, int64_t d, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Tensor t({n, d});
  for (int64_t i = 0; i < t.size(); ++i) t.data()[i] = u(rng);
  return t;
}

}  // namespace vprfilter::bench
