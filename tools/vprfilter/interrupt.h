#pragma once

// Ctrl-C (SIGINT) as a clean stop for the long commands (calibrate, experiment): the first SIGINT
// only sets a flag that the library's StopCallback reads between steps, so the command stops
// after a complete checkpoint and says how to continue; a second SIGINT kills at once (the
// default action is restored by the first).

#include <stdexcept>
#include <string>

#include "vprfilter/core/callbacks.h"

namespace vprfilter::cli {

// The command line as given, for the "continue with" message (main.cc records it).
void SetCommandLine(int argc, const char* const* argv);
// The recorded command line, shell-quoted, with `flag` appended unless it is already there
// (empty `flag`: nothing appended).
std::string CommandLineWith(const std::string& flag);

// While alive (in one process: under MPI the launcher handles SIGINT), SIGINT sets the flag
// instead of killing the process; the previous handler is restored on destruction.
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

// Thrown by a command that stopped on SIGINT; main.cc prints the message (the whole text, on
// stderr) and exits with status 130 (128 + SIGINT, as shells report it).
class Interrupted : public std::runtime_error {
 public:
  explicit Interrupted(const std::string& message) : std::runtime_error(message) {}
};
inline constexpr int kInterruptedExitStatus = 130;

}  // namespace vprfilter::cli
