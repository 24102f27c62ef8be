#pragma once

// Thread counts without process-wide side effects: omp_set_num_threads changes the calling
// thread's default for every later parallel region, including the embedding program's own. The
// library sets its count only around its own parallel work and restores the caller's afterwards.

#include <omp.h>

namespace vprfilter::internal {

class ScopedOmpThreads {
 public:
  // num_threads <= 0 leaves the caller's setting alone (the library then uses it as well).
  explicit ScopedOmpThreads(int num_threads) {
    if (num_threads <= 0) return;
    saved_ = omp_get_max_threads();
    omp_set_num_threads(num_threads);
  }
  ~ScopedOmpThreads() {
    if (saved_ > 0) omp_set_num_threads(saved_);
  }
  ScopedOmpThreads(const ScopedOmpThreads&) = delete;
  ScopedOmpThreads& operator=(const ScopedOmpThreads&) = delete;

 private:
  int saved_ = 0;  // 0: nothing to restore
};

}  // namespace vprfilter::internal
