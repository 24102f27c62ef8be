#pragma once

// How library code reports to its caller. The library never prints: long operations take a
// progress callback, and anything the caller should know but that is not an error (a cache entry
// ignored, a filter used although it was calibrated for other weights) goes to a warning callback.
// An empty callback drops the message; the CLI passes callbacks that print to stderr.

#include <functional>
#include <string>

namespace vprfilter {

// A complete, human-readable sentence without a trailing newline.
using WarningCallback = std::function<void(const std::string& message)>;

// Reports a message if the callback is set.
inline void Warn(const WarningCallback& warning, const std::string& message) {
  if (warning) warning(message);
}

}  // namespace vprfilter
