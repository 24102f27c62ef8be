#pragma once

// Small helpers shared by the benchmarks (header-only, so benchmarks that link only the library,
// not bench_support's OpenCV dnn, can use them).

#include <sys/resource.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <random>

#include "vprfilter/core/tensor.h"

namespace vprfilter::bench {

using Clock = std::chrono::steady_clock;
inline double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

// Peak resident memory of this process so far (ru_maxrss is in KiB on Linux).
inline double PeakRssMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;
}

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
