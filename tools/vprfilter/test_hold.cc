#include "test_hold.h"

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <utility>

#include "vprfilter/core/error.h"

namespace vprfilter::cli {

CalibrationProgressCallback WithTestHold(CalibrationProgressCallback progress) {
  const char* file = std::getenv("VPRFILTER_TEST_HOLD_AFTER_CHECKPOINT");
  if (file == nullptr || *file == '\0') return progress;
  // Shared by the copies of the callback (experiment runs several calibrations): one hold.
  auto held = std::make_shared<bool>(false);
  return [progress = std::move(progress), path = std::string(file),
          held](const CalibrationProgress& p) {
    if (progress) progress(p);
    using Event = CalibrationProgress::Event;
    // Both are reported after the checkpoint that holds them is in place.
    const bool checkpointed =
        p.event == Event::kSetDone || (p.joint && p.event == Event::kIteration);
    if (*held || !checkpointed) return;
    *held = true;
    if (!std::ofstream(path)) {
      throw Error("VPRFILTER_TEST_HOLD_AFTER_CHECKPOINT: cannot create " + path);
    }
    // Sleeps (signals only set the interrupt flag, which is read once the run goes on).
    while (std::filesystem::exists(path)) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  };
}

}  // namespace vprfilter::cli
