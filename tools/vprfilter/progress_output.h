#pragma once

// The CLI's progress lines on stderr. The library reports progress through callbacks
// (vprfilter/core/callbacks.h); these turn the reports into the lines the commands print.

#include <chrono>
#include <cstddef>
#include <string>

#include "vprfilter/calibration/calibration_run.h"

namespace vprfilter::cli {

// Progress lines in the form "[i/N] <label> in 0.12 s (83.1 img/s, ETA 4 s)".
// Lines are throttled to about two per second; the last item is always reported.
class ProgressReporter {
 public:
  ProgressReporter(std::string label, size_t total, bool quiet = false, std::string unit = "img");
  // Reports that `done` of `total` items are finished.
  void Update(size_t done);
  double elapsed_seconds() const;

 private:
  std::string label_;
  std::string unit_;
  size_t total_;
  bool quiet_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_print_;
};

// The lines of a calibration run: "resuming: ...", "[k/K] set i/N (query q, reference r):
// iteration in 1.23 s, ETA 45 s" and "[i/N] calibration sets in 12.3 s (...)".
void PrintCalibrationProgress(const CalibrationProgress& progress);

}  // namespace vprfilter::cli
