#pragma once

// For tests only: a run held at an observed moment, so that a test can signal or kill it when it
// provably has not finished, whatever the machine's speed (tests/tools/kill_resume_soak_test.cc,
// tests/parallel/mpi_cli_test.cc). With VPRFILTER_TEST_HOLD_AFTER_CHECKPOINT=FILE in the
// environment, `calibrate` and `experiment` hold right after the first calibration checkpoint this
// process writes (a round of sets; aggregate joint: an iteration): they create FILE, sleep until
// FILE is removed, then go on. Under MPI rank 0 holds (it writes the checkpoints); the other ranks
// then wait for it in their next collective call. Without the variable nothing changes.

#include "vprfilter/calibration/calibration_run.h"

namespace vprfilter::cli {

// `progress` (may be empty) with the hold added when the variable is set.
CalibrationProgressCallback WithTestHold(CalibrationProgressCallback progress);

}  // namespace vprfilter::cli
