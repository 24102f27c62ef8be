#pragma once

#include <stdexcept>
#include <string>

namespace vprfilter {

// Every user-facing failure (bad file, bad option, unsupported layer) is reported as an Error whose
// message names the offending file, option field ("DescribeImagesOptions::batch_size"; the CLI
// shows its flag instead) or layer and what was expected. The CLI prints it and exits non-zero.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

}  // namespace vprfilter
