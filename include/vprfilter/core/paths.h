#pragma once

#include <filesystem>
#include <string>

namespace vprfilter {

// Where the shared data and models live, as an absolute path: $VPRFILTER_SHARED if set (a
// relative value is resolved against the working directory, as for any other path), else
// ../shared beside the repository root (fixed at build time, so it does not depend on the working
// directory).
std::filesystem::path SharedDataDir();

// Replaces every "${VPRFILTER_SHARED}" in `text` by SharedDataDir().
std::string ExpandSharedDir(const std::string& text);

// The version string of the toolkit ("0.1.0").
const char* ToolkitVersion();

}  // namespace vprfilter
