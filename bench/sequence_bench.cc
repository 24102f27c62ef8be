// Sequence matching at Nordland size (issue 9): a Q x R distance matrix (default 3576 x 3576, a
// noisy diagonal) searched with OpenSeqSLAM's default parameters, both placements, and the
// streaming form frame by frame. Prints seconds; the batch search must take under 2 s on 2 cores.
// Usage: sequence_bench [Q [R [threads]]]

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "bench_util.h"
#include "vprfilter/sequence/sequence_matcher.h"

using vprfilter::bench::Clock;
using vprfilter::bench::Seconds;

int main(int argc, char** argv) {
  const int64_t q = argc > 1 ? std::atoll(argv[1]) : 3576;
  const int64_t r = argc > 2 ? std::atoll(argv[2]) : 3576;
  const int threads = argc > 3 ? std::atoi(argv[3]) : 0;
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  vprfilter::Tensor d({q, r});
  for (int64_t i = 0; i < q; ++i) {
    for (int64_t j = 0; j < r; ++j) {
      d.data()[i * r + j] = u(rng) + (j == i * r / q ? 0.0f : 0.5f);
    }
  }
  vprfilter::SequenceOptions options;  // OpenSeqSLAM's defaults
  options.num_threads = threads;
  std::printf("queries %lld  references %lld  ds %lld  v %.2f..%.2f  R %lld  Rwindow %lld\n",
              static_cast<long long>(q), static_cast<long long>(r),
              static_cast<long long>(options.ds), options.vmin, options.vmax,
              static_cast<long long>(options.contrast_window),
              static_cast<long long>(options.uniqueness_window));
  int64_t correct = 0;
  for (const auto placement :
       {vprfilter::SequencePlacement::kOriginal, vprfilter::SequencePlacement::kCausal}) {
    options.placement = placement;
    vprfilter::MatchSequences(d, options);  // warm-up (page faults, thread pool)
    const auto start = Clock::now();
    const auto matches = vprfilter::MatchSequences(d, options);
    const double seconds = Seconds(start);
    int64_t matched = 0, hits = 0;
    for (const auto& m : matches) {
      matched += m.matched();
      hits += m.matched() && std::llabs(m.reference - m.query * r / q) <= 1;
    }
    correct += hits;
    std::printf("batch %-8s  %.3f s  matched %lld  within +-1 of the diagonal %lld\n",
                vprfilter::ToString(placement), seconds, static_cast<long long>(matched),
                static_cast<long long>(hits));
  }
  options.placement = vprfilter::SequencePlacement::kCausal;
  vprfilter::SequenceMatcher stream(r, options);
  const auto start = Clock::now();
  for (int64_t i = 0; i < q; ++i) stream.Push(d.data() + i * r, r);
  const double seconds = Seconds(start);
  std::printf("streaming causal  %.3f s  (%.3f ms per frame, one thread)\n", seconds,
              1000 * seconds / static_cast<double>(q));
  return correct > 0 ? 0 : 1;
}
