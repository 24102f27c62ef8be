// Matching at scale (issue item 8): R random references x Q random queries x D, cosine distances
// by blocked sgemm (or SAD by SadDistanceBlock) in BlockedTopMatches keeping the top N per query,
// versus the full Q x R matrix. Prints seconds and the peak resident memory. Usage:
// matching_bench [R [Q [D [block [cosine|sad]]]]] (default 100000 200 2560 4096 cosine);
// Nordland's seqslam-pixels size is `matching_bench 3576 3576 2048 4096 sad`.

#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "bench_util.h"
#include "vprfilter/matching/top_matches.h"

using vprfilter::bench::Clock;
using vprfilter::bench::PeakRssMiB;
using vprfilter::bench::Seconds;

int main(int argc, char** argv) {
  const int64_t r = argc > 1 ? std::atoll(argv[1]) : 100000;
  const int64_t q = argc > 2 ? std::atoll(argv[2]) : 200;
  const int64_t d = argc > 3 ? std::atoll(argv[3]) : 2560;
  const int64_t block = argc > 4 ? std::atoll(argv[4]) : vprfilter::kDefaultReferenceBlock;
  const vprfilter::DistanceKind distance =
      argc > 5 ? vprfilter::DistanceKindFromString(argv[5]) : vprfilter::DistanceKind::kCosine;
  const vprfilter::Tensor references = vprfilter::bench::RandomUniform(r, d, 1);
  const vprfilter::Tensor queries = vprfilter::bench::RandomUniform(q, d, 2);
  const double inputs_mib = (r + q) * d * 4.0 / (1024 * 1024);
  std::printf("references %lld  queries %lld  D %lld  block %lld  distance %s  inputs %.0f MiB\n",
              static_cast<long long>(r), static_cast<long long>(q), static_cast<long long>(d),
              static_cast<long long>(block), vprfilter::ToString(distance), inputs_mib);
  vprfilter::TopMatchOptions options;
  options.k = 20;
  options.window = 10;
  options.block_size = block;
  options.distance = distance;
  // Cosine: a multiply-add per value; SAD: a subtraction, an absolute value and an addition.
  const double flops = (distance == vprfilter::DistanceKind::kSad ? 3.0 : 2.0) * q * r * d;
  // Top-only first: the peak RSS printed after it is inputs + one block, before the full matrix.
  auto start = Clock::now();
  const auto top = vprfilter::BlockedTopMatches(queries, references, options);
  const double top_s = Seconds(start);
  std::printf("top-only (blocked)  %.3f s  %.1f GFLOP/s  peak RSS %.0f MiB\n", top_s,
              flops / top_s * 1e-9, PeakRssMiB());
  options.keep_distances = true;
  start = Clock::now();
  const auto full = vprfilter::BlockedTopMatches(queries, references, options);
  const double full_s = Seconds(start);
  std::printf("full matrix kept    %.3f s  %.1f GFLOP/s  peak RSS %.0f MiB (matrix %.0f MiB)\n",
              full_s, flops / full_s * 1e-9, PeakRssMiB(), q * r * 4.0 / (1024 * 1024));
  return top.matches.size() == full.matches.size() ? 0 : 1;
}
