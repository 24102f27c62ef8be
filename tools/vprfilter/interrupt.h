#pragma once

// Ctrl-C (SIGINT) and SIGTERM (what `kill`, systemd and container runtimes send first) as a clean
// stop for the long commands (calibrate, experiment): the first signal only sets a flag that the
// library's StopCallback reads between steps, so the command stops after a complete checkpoint and
// says how to continue; a second signal of the same kind kills at once (the first restores its
// default action).

#include <stdexcept>
#include <string>

#include "vprfilter/core/callbacks.h"

namespace vprfilter::cli {

// The command line as given, for the "continue with" message (main.cc records it).
void SetCommandLine(int argc, const char* const* argv);
// The recorded command line, shell-quoted, with `flag` appended unless it is already there
// (empty `flag`: nothing appended).
std::string CommandLineWith(const std::string& flag);

// While alive (in one process: under MPI the launcher handles the signals), SIGINT and SIGTERM set
// the flag instead of ending the process; the previous handlers are restored on destruction.
class ScopedInterruptHandler {
 public:
  ScopedInterruptHandler();
  ~ScopedInterruptHandler();
  ScopedInterruptHandler(const ScopedInterruptHandler&) = delete;
  ScopedInterruptHandler& operator=(const ScopedInterruptHandler&) = delete;

  // Reads the flag: what the library options' should_stop is set to. Empty when no handler was
  // installed (more than one rank), so the library is never asked to stop.
  StopCallback should_stop() const;

 private:
  bool installed_ = false;
};

// Thrown by a command that stopped on a signal; main.cc prints the message (the whole text, on
// stderr) and exits with 128 + the signal's number, as shells report it: 130 for SIGINT, 143 for
// SIGTERM.
class Interrupted : public std::runtime_error {
 public:
  explicit Interrupted(const std::string& message);
  int exit_status() const;
  // "SIGINT" or "SIGTERM": the signal that asked to stop, for the message.
  static std::string SignalName();

 private:
  int signal_number_;
};

}  // namespace vprfilter::cli
