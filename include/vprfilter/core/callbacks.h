#pragma once

// How library code reports to its caller. The library never prints: long operations take a
// progress callback, and anything the caller should know but that is not an error (a cache entry
// ignored, a filter used although it was calibrated for other weights) goes to a warning callback.
// An empty callback drops the message; the CLI passes callbacks that print to stderr.

#include <functional>
#include <string>

#include "vprfilter/core/error.h"

namespace vprfilter {

// A complete, human-readable sentence without a trailing newline.
using WarningCallback = std::function<void(const std::string& message)>;

// Reports a message if the callback is set.
inline void Warn(const WarningCallback& warning, const std::string& message) {
  if (warning) warning(message);
}

// Asked by a long operation between its steps (after each step's results are saved, where it
// saves any) whether to stop early; true stops it with a Stopped error. An empty callback never
// stops. It is called on the caller's thread and should only read a flag (the CLI's is set by
// its SIGINT handler), so that it is cheap enough to be asked often.
using StopCallback = std::function<bool()>;

// What an operation throws when its StopCallback asked it to stop. Subclasses say how far it got
// and how to continue (CalibrationStopped).
class Stopped : public Error {
 public:
  explicit Stopped(const std::string& message) : Error(message) {}
};

// True if the callback is set and asks to stop.
inline bool StopRequested(const StopCallback& should_stop) { return should_stop && should_stop(); }

}  // namespace vprfilter
