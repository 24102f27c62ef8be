// A filter file (docs/filter_format.md): as a filter, and as a calibration record's per-set
// results (what resume and the inspecting tools read).
#include "fuzz_support.h"
#include "vprfilter/calibration/calibrated_filter.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/filtering/feature_map_filter.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vprfilter;
  const std::string path = fuzz::WriteInput(data, size, ".json");
  fuzz::ExpectOnlyErrors([&] { ReadFeatureMapFilter(path); });
  fuzz::ExpectOnlyErrors([&] { SetResultsFromJson(ReadJsonObject(path, "filter file")); });
  return 0;
}
