#include "vprfilter/core/json_file.h"

#include <fstream>
#include <sstream>

#include "vprfilter/core/error.h"

namespace vprfilter {

nlohmann::json ReadJsonObject(const std::string& path, const std::string& what) {
  std::ifstream in(path);
  if (!in) throw Error("cannot open " + what + " " + path);
  std::stringstream text;
  text << in.rdbuf();
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(text.str());
  } catch (const nlohmann::json::exception& e) {
    // parse_error, and out_of_range for a number too large for a double (found by fuzzing).
    throw Error(what + " " + path + " is not valid JSON: " + e.what());
  }
  if (!doc.is_object())
    throw Error(what + " " + path + ": expected a JSON object at the top level");
  return doc;
}

}  // namespace vprfilter
