#include "vprfilter/sequence/sequence_json.h"

#include <utility>

#include "vprfilter/core/error.h"

namespace vprfilter {

using nlohmann::json;

SequenceOptions SequenceOptionsFromJson(const json& object, const std::string& where,
                                        SequenceOptions base) {
  if (!object.is_object()) throw Error(where + ": expected an object of sequence options");
  SequenceOptions o = std::move(base);
  for (const auto& [key, value] : object.items()) {
    try {
      if (key == "ds") {
        o.ds = value.get<int64_t>();
      } else if (key == "vmin") {
        o.vmin = value.get<double>();
      } else if (key == "vmax") {
        o.vmax = value.get<double>();
      } else if (key == "contrast_enhancement") {
        o.contrast_enhancement = value.get<bool>();
      } else if (key == "contrast_window") {
        o.contrast_window = value.get<int64_t>();
      } else if (key == "uniqueness_window") {
        o.uniqueness_window = value.get<int64_t>();
      } else if (key == "placement") {
        o.placement = SequencePlacementFromString(value.get<std::string>());
      } else if (key == "num_threads") {
        o.num_threads = value.get<int>();
      } else {
        throw Error(where + ": unknown key '" + key +
                    "' (ds, vmin, vmax, contrast_enhancement, contrast_window, uniqueness_window, "
                    "placement or num_threads; docs/sequence.md)");
      }
    } catch (const json::exception&) {
      throw Error(where + ": key '" + key + "' has the wrong type");
    } catch (const Error& e) {
      // Names the key for the placement's error too.
      if (std::string(e.what()).find(where) == 0) throw;
      throw Error(where + ": key '" + key + "': " + e.what());
    }
  }
  try {
    o.Check();
  } catch (const Error& e) {
    throw Error(where + ": " + e.what());
  }
  return o;
}

}  // namespace vprfilter
