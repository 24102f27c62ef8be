#include "vprfilter/core/paths.h"

#include <cstdlib>

namespace vprfilter {

std::filesystem::path SharedDataDir() {
  // Absolute like every other path variable: a relative value means the working directory's, not
  // the folder of the card or config that names ${VPRFILTER_SHARED}.
  const char* env = std::getenv("VPRFILTER_SHARED");
  if (env != nullptr && env[0] != '\0') {
    return std::filesystem::absolute(std::filesystem::path(env)).lexically_normal();
  }
  return (std::filesystem::path(VPRFILTER_SOURCE_DIR) / ".." / "shared").lexically_normal();
}

std::string ExpandSharedDir(const std::string& text) {
  static const std::string kVariable = "${VPRFILTER_SHARED}";
  std::string out = text;
  const std::string dir = SharedDataDir().string();
  for (size_t pos = out.find(kVariable); pos != std::string::npos;
       pos = out.find(kVariable, pos + dir.size())) {
    out.replace(pos, kVariable.size(), dir);
  }
  return out;
}

const char* ToolkitVersion() { return VPRFILTER_VERSION; }

}  // namespace vprfilter
