#include "progress_output.h"

#include <fmt/format.h>

#include <cstdio>
#include <utility>

#include "parallel_cli.h"

namespace vprfilter::cli {

ProgressReporter::ProgressReporter(std::string label, size_t total, bool quiet, std::string unit)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(total),
      quiet_(quiet || !IsRootRank()),  // one rank reports
      start_(std::chrono::steady_clock::now()),
      last_print_(start_) {}

double ProgressReporter::elapsed_seconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

void ProgressReporter::Update(size_t done) {
  if (quiet_) return;
  const auto now = std::chrono::steady_clock::now();
  if (done < total_ && now - last_print_ < std::chrono::milliseconds(500)) return;
  last_print_ = now;
  const double elapsed = elapsed_seconds();
  const double rate = elapsed > 0 ? static_cast<double>(done) / elapsed : 0.0;
  std::string line = fmt::format("[{}/{}] {} in {:.2f} s", done, total_, label_, elapsed);
  if (rate > 0) {
    line += fmt::format(" ({:.1f} {}/s", rate, unit_);
    if (done < total_) line += fmt::format(", ETA {:.0f} s", (total_ - done) / rate);
    line += ")";
  }
  std::fprintf(stderr, "%s\n", line.c_str());
}

void PrintCalibrationProgress(const CalibrationProgress& p) {
  if (!IsRootRank()) return;
  switch (p.event) {
    case CalibrationProgress::Event::kResumed:
      if (p.joint) {
        fmt::print(stderr, "resuming: {} of {} iterations of the joint search done ({})\n",
                   p.iteration, p.iterations, p.checkpoint_path);
      } else {
        fmt::print(stderr, "resuming: {} of {} calibration sets done ({})\n", p.sets_done, p.sets,
                   p.checkpoint_path);
      }
      break;
    case CalibrationProgress::Event::kIteration:
      if (p.joint) {
        fmt::print(stderr,
                   "[{}/{}] joint search over {} sets: iteration in {:.2f} s, ETA {:.0f} s\n",
                   p.iteration, p.iterations, p.sets, p.seconds, p.eta_seconds);
        break;
      }
      fmt::print(
          stderr,
          "[{}/{}] set {}/{} (query {}, reference {}): iteration in {:.2f} s, ETA {:.0f} s\n",
          p.iteration, p.iterations, p.set, p.sets, p.query, p.reference, p.seconds, p.eta_seconds);
      break;
    case CalibrationProgress::Event::kSoftStep:
      // Every step would flood the terminal: every 10th and the last.
      if (p.iteration % 10 == 0 || p.iteration == p.iterations) {
        fmt::print(stderr, "[{}/{}] soft filter over {} sets, {}: {:.1f} s, ETA {:.0f} s\n",
                   p.iteration, p.iterations, p.sets, p.phase, p.seconds, p.eta_seconds);
      }
      break;
    case CalibrationProgress::Event::kSetDone:
      fmt::print(stderr, "[{}/{}] calibration sets in {:.1f} s ({} maps selected, ETA {:.0f} s)\n",
                 p.set, p.sets, p.seconds, p.maps_selected, p.eta_seconds);
      break;
  }
}

}  // namespace vprfilter::cli
